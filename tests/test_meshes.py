"""Mesh obstacles (twin/meshes.py): footprints by hand, a U-shaped mesh's inside left free (its convex
hull would fill it), the lidar against the boxes, formats, and errors naming the file and field."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import trimesh

from tests.helpers import write_scenario
from twin import meshes, rosmap, scenario, scenes, staticmap
from twin.episode import Episode


def _box(extents, center) -> trimesh.Trimesh:
    return trimesh.creation.box(extents=extents, transform=trimesh.transformations.translation_matrix(center))


def test_a_box_meshs_footprint_is_the_cells_it_covers_or_crosses(tmp_path: Path) -> None:
    # a 1 x 2 x 0.8 m box over [0.01, 1.01] x [0.01, 2.01]: the cells whose centres lie inside (0.025 ..
    # 0.975 along x: 20) and those its faces cross (x = 1.01 lies in the cell [1.00, 1.05)): 21 x 41
    # cells of 0.05 m from (0, 0); one run repeated on every row, so one box, 1.05 x 2.05 m, 0.8 m high
    _box((1.0, 2.0, 0.8), (0.51, 1.01, 0.4)).export(tmp_path / "b.stl")
    v, f = meshes.load(tmp_path / "b.stl", 1.0, 0.0, 0.0, 0.0)
    fp = meshes.footprint(tmp_path / "b.stl", v, f, (0.1, 0.5), 0.05)
    rows, cols = np.nonzero(fp.occupied)
    assert fp.occupied.sum() == 21 * 41
    lo = np.array(fp.origin_xy) + 0.05 * np.array([cols.min(), rows.min()])
    np.testing.assert_allclose(lo, [0.0, 0.0], atol=1e-9)
    boxes, top = meshes.obstacle_boxes(tmp_path / "b.stl", 1.0, 0.0, 0.0, 0.0, (0.1, 0.5), 0.05)
    assert top == pytest.approx(0.8) and len(boxes) == 1
    (cx, cy), (sx, sy), yaw = boxes[0]
    assert (cx, cy) == pytest.approx((0.525, 1.025)) and yaw == 0.0
    assert (sx, sy) == pytest.approx((1.05 - 2 * rosmap.SHRINK_M, 2.05 - 2 * rosmap.SHRINK_M))
    # scaled by 2, turned by 90 deg and moved to (5, 0): the box's corners go to (5 - 4.02, 0.02) and
    # (5 - 0.02, 2.02): the footprint spans x [0.95, 5.0], y [0.0, 2.05] in whole cells
    boxes, top = meshes.obstacle_boxes(tmp_path / "b.stl", 2.0, 5.0, 0.0, math.pi / 2, (0.1,), 0.05)
    assert top == pytest.approx(1.6) and len(boxes) == 1
    (cx, cy), (sx, sy), _ = boxes[0]
    assert (cx - sx / 2, cx + sx / 2, cy - sy / 2, cy + sy / 2) == pytest.approx((0.95, 5.0, 0.0, 2.05), abs=1e-5)


def test_stl_obj_and_ply_give_the_same_footprint(tmp_path: Path) -> None:
    # faces off the cell grid: STL stores float32, which moves a face on a grid line to either side
    mesh = trimesh.util.concatenate(
        [_box((0.4, 0.4, 1.0), (0.31, 0.31, 0.5)), _box((2.0, 0.2, 0.6), (1.01, 2.01, 0.3))]
    )
    got = []
    for ext in ("stl", "obj", "ply"):
        mesh.export(tmp_path / f"m.{ext}")
        got.append(meshes.obstacle_boxes(tmp_path / f"m.{ext}", 1.0, 0.0, 0.0, 0.0, (0.1, 0.5, 1.0), 0.05))
    assert got[0] == got[1] == got[2]
    # the section at 0.1 m holds both boxes, and the tall one alone reaches the top
    assert got[0][1] == pytest.approx(1.0) and len(got[0][0]) >= 2


def _u(tmp_path: Path) -> Path:
    # a U of 0.2 m walls, 3 m wide, open toward +y: its inside spans x in [-1.29, 1.31] from y = -1.29
    # (moved by 0.01 m off the cell grid)
    walls = [
        ((3.0, 0.2, 1.0), (0.01, -1.39, 0.5)),
        ((0.2, 3.0, 1.0), (-1.39, 0.01, 0.5)),
        ((0.2, 3.0, 1.0), (1.41, 0.01, 0.5)),
    ]
    trimesh.util.concatenate([_box(e, c) for e, c in walls]).export(tmp_path / "u.stl")
    return write_scenario(
        tmp_path,
        """
        version: 1
        name: u
        timeout_s: 1
        robot: {start: {x: 0.0, y: -0.5, yaw_rad: 1.5707963267948966}}
        goal: {x: 0.0, y: 0.5}
        lidar: {noise_sigma_m: 0.0}
        obstacles:
          - {type: mesh, file: u.stl}
    """,
    )


def test_a_u_shaped_mesh_leaves_its_inside_free(tmp_path: Path) -> None:
    path = _u(tmp_path)
    hull = trimesh.load(tmp_path / "u.stl").convex_hull  # what MuJoCo's collision would fill
    for point in ([0.0, -0.5, 0.5], [0.0, 0.5, 0.5]):  # inside every face's plane
        assert np.all(np.einsum("ij,ij->i", hull.face_normals, point - hull.triangles[:, 0]) < 0)
    sc, p = scenario.load(path)  # the goal inside the U is accepted: it is checked against the boxes
    resolved = scenes.resolve(sc, p, None)
    assert all(o.type == "box" and o.height_m == pytest.approx(1.0) for o in resolved.obstacles)
    grid = staticmap.from_scenario(resolved)
    res = grid.resolution_m

    def occupied(x: float, y: float) -> bool:
        return bool(grid.occupied[int((y - grid.origin_xy[1]) / res), int((x - grid.origin_xy[0]) / res)])

    # the static map inflates nothing: inside, one cell clear of the walls, every cell is free
    for x in np.arange(-1.2, 1.21, 0.1):
        for y in np.arange(-1.2, 1.6, 0.1):
            assert not occupied(x, y), (x, y)
    assert occupied(-1.4, 0.0) and occupied(0.0, -1.4) and occupied(1.4, 0.0)
    # the lidar, 0.098 m behind the base (facing +y: at (0, -0.598)), looking along -x: the left wall's
    # inner face is at x = -1.29, inside the cell [-1.30, -1.25), whose box edge the ray meets at 1.25 m
    ep = Episode.build(sc, p, None)
    mujoco.mj_forward(ep.world.model, ep.world.data)
    ranges = ep.lidar.scan()
    # beam at lidar angle a points along world angle yaw + pi + a = 3 pi / 2 + a; world -x is a = -pi / 2
    k = int(np.argmin(np.abs(ep.lidar.angles_rad + math.pi / 2)))
    assert ep.lidar.angles_rad[k] == pytest.approx(-math.pi / 2, abs=1e-9)
    assert ranges[k] == pytest.approx(1.25, abs=1e-4)
    # and out of the open end (world +y: a = pi) the beams within 20 deg of it pass between the arms
    # tops (y = 1.51, x = +-1.29: 1.29 / tan(20 deg) = 3.5 m ahead of the lidar, beyond them)
    off = np.abs(np.angle(np.exp(1j * (ep.lidar.angles_rad - math.pi))))
    assert np.all(np.isinf(ranges[off < math.radians(20)]))


@pytest.mark.parametrize(
    "name,content,slices,message",
    [
        ("m.stl", None, "[0.1]", "no such mesh file"),
        ("m.stl", b"not a mesh at all", "[0.1]", "the file holds no triangles"),
        ("m.abc", b"1 2 3", "[0.1]", "not a mesh trimesh can read"),
        ("m.stl", "box", "[2.0]", "no section at slice heights [2.0] m"),
    ],
)
def test_bad_meshes_are_named_by_file_line_and_field(tmp_path: Path, name, content, slices, message) -> None:
    if content == "box":
        _box((1.0, 1.0, 1.0), (3.0, 3.0, 0.5)).export(tmp_path / name)
    elif content is not None:
        (tmp_path / name).write_bytes(content)
    path = write_scenario(
        tmp_path,
        f"""
        version: 1
        name: bad
        timeout_s: 1
        goal: {{x: 1.0, y: 0.0}}
        obstacles:
          - {{type: mesh, file: {name}, slice_heights_m: {slices}}}
    """,
    )
    sc, p = scenario.load(path)
    with pytest.raises(scenario.ScenarioError) as e:
        scenes.resolve(sc, p, None)
    text = str(e.value)
    assert f"{path}:7:" in text and "obstacles.0.file" in text and str(tmp_path / name) in text
    assert message in text


def test_mesh_fields_are_checked_with_the_scenario(tmp_path: Path) -> None:
    path = write_scenario(
        tmp_path,
        """
        version: 1
        name: bad
        timeout_s: 1
        goal: {x: 1.0, y: 0.0}
        obstacles:
          - {type: mesh, file: m.stl, scale: 0, slice_heights_m: [-0.5]}
    """,
    )
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.load(path)
    text = str(e.value)
    assert "obstacles.0.scale" in text and "obstacles.0.slice_heights_m" in text


def test_a_mesh_is_drawn_as_itself_and_its_footprint_only_felt(tmp_path: Path) -> None:
    # videos show the mesh (a visual geom nothing collides with or scans), not its footprint's boxes,
    # which the physics, the lidar (the test above) and the static map keep
    from twin import gl, render

    gl.select_backend()
    path = _u(tmp_path)
    sc, p = scenario.load(path)
    resolved = scenes.resolve(sc, p, None)
    assert resolved.visuals == (scenario.VisualMesh(file=str(tmp_path / "u.stl")),)
    assert all(not o.drawn for o in resolved.obstacles)
    assert scenes.resolve(resolved, p, None) == resolved  # resolved once for all
    ep = Episode.build(sc, p, None)
    m, d = ep.world.model, ep.world.data
    assert np.array_equal(np.sort(ep.world.undrawn_geoms), np.sort(ep.world.obstacle_geoms))
    mesh = m.geom("visual_0").id
    assert m.geom_type[mesh] == mujoco.mjtGeom.mjGEOM_MESH and m.geom_group[mesh] == 2
    assert m.geom_contype[mesh] == 0 and m.geom_conaffinity[mesh] == 0
    mujoco.mj_forward(m, d)
    # where the mesh lies: its world bounding box is the STL's, x and y in [-1.49, 1.51], z in [0, 1]
    r = d.geom_xmat[mesh].reshape(3, 3)
    centre = d.geom_xpos[mesh] + r @ m.geom_aabb[mesh][:3]
    half = np.abs(r) @ m.geom_aabb[mesh][3:]
    np.testing.assert_allclose(centre - half, [-1.49, -1.49, 0.0], atol=1e-5)
    np.testing.assert_allclose(centre + half, [1.51, 1.51, 1.0], atol=1e-5)

    opts = render.VideoOptions(camera="overview", width=320, height=320, overlays=False)
    scene = render.SceneRenderer(ep.world, ep.scenario, opts, ep.people_ids)
    try:
        camera = mujoco.MjvCamera()
        camera.lookat[:] = (0.0, 0.0, 0.0)
        camera.distance, camera.elevation, camera.azimuth = 6.0, -90.0, 90.0
        scene.renderer.update_scene(scene.data, camera, scene.option)
        shown = {int(g.objid) for g in scene.renderer.scene.geoms[: scene.renderer.scene.ngeom] if g.objtype == 5}
        assert mesh in shown and not shown & set(ep.world.undrawn_geoms.tolist())
        frame = scene.renderer.render().astype(int)
        px = render.project(scene.renderer.scene, np.array([[-1.39, 0.0, 1.0], [0.0, 0.0, 0.0]]), 320, 320)
        (wall_c, wall_r), (in_c, in_r) = np.round(px).astype(int)
        wall, inside = frame[wall_r, wall_c], frame[in_r, in_c]
        assert wall[0] - wall[2] > 15  # the mesh's brown (0.55, 0.5, 0.45) on the left arm's top
        assert abs(inside[0] - inside[2]) < 6  # the grey floor inside the U
    finally:
        scene.close()
    # the simulation's boxes stay opaque: the rays skip fully transparent geoms
    assert np.all(m.geom_rgba[ep.world.obstacle_geoms, 3] == 1.0)


def test_a_visual_mesh_of_ones_own_is_checked_with_the_scenario(tmp_path: Path) -> None:
    _box((1.0, 1.0, 1.0), (0.0, 0.0, 0.5)).export(tmp_path / "deco.obj")
    path = write_scenario(
        tmp_path,
        """
        version: 1
        name: deco
        timeout_s: 1
        goal: {x: 2.0, y: 0.0}
        visuals:
          - {file: deco.obj, pose: {x: 5.0, y: 0.0}}
          - {file: missing.obj}
    """,
    )
    sc, p = scenario.load(path)
    with pytest.raises(scenario.ScenarioError, match=r"t.yaml:8:\d+: visuals.1.file: .*missing.obj: no such mesh file"):
        scenes.resolve(sc, p, None)
    sc = sc.model_copy(update={"visuals": sc.visuals[:1]})
    ep = Episode.build(sc, p, None)  # drawn only: no obstacle, no static map
    assert ep.scenario.obstacles == () and ep.world.model.geom("visual_0").contype == 0
    assert ep.scenario.visuals[0].file == str(tmp_path / "deco.obj")


def test_a_log_whose_mesh_is_gone_draws_the_footprint_instead(tmp_path: Path) -> None:
    # a log names its visual meshes by their files (twin render rebuilds the world from the logged scenario)
    from twin import render

    sc, p = scenario.load(_u(tmp_path))
    resolved = scenes.resolve(sc, p, None)
    assert render.drawable(resolved) == (resolved, [])
    (tmp_path / "u.stl").rename(tmp_path / "elsewhere.stl")
    shown, notes = render.drawable(resolved)
    assert shown.visuals == () and all(o.drawn for o in shown.obstacles)
    assert [(o.center, o.size) for o in shown.obstacles] == [(o.center, o.size) for o in resolved.obstacles]
    assert notes == [f"visuals.0: {tmp_path / 'u.stl'} is not here; the video draws the meshes' footprints instead"]
