"""The ETH/UCY recordings' obstacles (twin/scenes.py): registration fitted from the tracks, the
objective check that people do not walk through them, and the `scene:` field in the twin (physics,
lidar, static map, errors). Needs the data directory (skipped without it)."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from planner.tracks import read_tracks
from tests.helpers import REPO, require_data_dir
from twin import scenario, scenes, staticmap
from twin.episode import Episode
from twin.scenario import Cylinder, Pose2D, Wall


def _samples(data: Path, name: str) -> np.ndarray:
    tracks = read_tracks(data / scenes.SCENES[name].benchmark)
    return np.concatenate([t.xy for t in tracks.tracks])


def _inside(obstacles, xy: np.ndarray) -> np.ndarray:
    """(N,) bool: inside a cylinder, within a wall segment's box (half a thickness past its ends, as
    twin.world builds it), or inside a closed wall outline (even-odd rule)."""
    hit = np.zeros(len(xy), dtype=bool)
    for o in obstacles:
        if isinstance(o, Cylinder):
            hit |= np.hypot(*(xy - np.array(o.center)).T) < o.radius_m
            continue
        p, half = np.array(o.points), o.thickness_m / 2
        for a, b in zip(p[:-1], p[1:]):
            u = (b - a) / np.linalg.norm(b - a)
            along, across = (xy - a) @ u, (xy - a) @ np.array([-u[1], u[0]])
            hit |= (along > -half) & (along < np.linalg.norm(b - a) + half) & (np.abs(across) < half)
        if np.linalg.norm(p[0] - p[-1]) < 1e-6:
            x, y = xy[:, 0], xy[:, 1]
            crossings = np.zeros(len(xy), dtype=bool)
            for a, b in zip(p[:-1], p[1:]):
                if a[1] == b[1]:
                    continue
                x_at = a[0] + (y - a[1]) * (b[0] - a[0]) / (b[1] - a[1])
                crossings ^= ((a[1] > y) != (b[1] > y)) & (x < x_at)
            hit |= crossings
    return hit


@pytest.mark.parametrize(
    ("name", "frame_offset", "rms_mm"),
    # ETH and HOTEL: the obsmat frame itself, to the benchmark's 2-decimal rounding (0.01 sqrt(1/6) m);
    # zara: one frame later, affine (zara02's obsmat samples lie 3 frames off the grid: interpolation)
    [("eth", 0, 5.0), ("hotel", 0, 5.0), ("zara1", 1, 1.0), ("zara2", 1, 10.0)],
)
def test_the_registration_is_fitted_from_the_tracks_with_a_small_residual(name, frame_offset, rms_mm):
    reg = scenes.load(name, require_data_dir()).registration
    assert reg.frame_offset == frame_offset and reg.samples > 4000
    assert reg.rms_m * 1e3 < rms_mm
    if name in ("eth", "hotel"):
        np.testing.assert_allclose(reg.matrix, np.eye(2), atol=1e-4)
        np.testing.assert_allclose(reg.offset, 0.0, atol=1e-3)
    else:  # the UCY benchmark frame is another one: x and y swap roles (SOURCE.md's warning)
        assert abs(reg.matrix[0, 1]) > 0.9 and abs(reg.matrix[1, 0]) > 0.9


@pytest.mark.parametrize("name", sorted(scenes.SCENES))
def test_people_do_not_walk_through_the_rebuilt_obstacles(name):
    # the objective check: at most 0.5 % of the recording's samples inside an obstacle
    data = require_data_dir()
    loaded = scenes.load(name, data)
    assert loaded.obstacles
    assert _inside(loaded.obstacles, _samples(data, name)).mean() <= 0.005


@pytest.mark.parametrize("name,pixel_m,line_m", [("eth", 0.15, 0.04), ("hotel", 0.24, 0.02)])
def test_the_rebuilt_eth_and_hotel_obstacles_are_the_dataset_authors_map_png(name, pixel_m, line_m):
    # map.xml (OpenTraj's) against map.png (the ETH authors'), both ways: every obstacle pixel near an
    # obstacle (ETH draws its walls wider than 0.2 m; HOTEL's map fills the shelter rebuilt as its
    # outline), every rebuilt centre line and pole on the pixels; a shifted map is refused
    data = require_data_dir()
    loaded, folder = scenes.load(name, data), data / scenes.SCENES[name].originals
    pixels = scenes.map_png_points(folder, loaded.registration)
    assert len(pixels) > 5000
    pixel_gap, line_gap = scenes.map_png_gaps(pixels, loaded.obstacles)
    assert pixel_gap < pixel_m and line_gap < line_m
    with pytest.raises(ValueError, match=r"map.png: its obstacles and map.xml's part by 0\.[5-9]"):
        scenes.check_map_png(pixels + [0.6, 0.0], loaded.obstacles, folder / "map.png")


def test_a_misregistered_map_puts_people_inside_it():
    # zara01's shop outline with the pixel convention swapped, and without the fitted transform: both
    # fail the check the shipped registration passes
    data = require_data_dir()
    folder, loaded = data / scenes.SCENES["zara1"].originals, scenes.load("zara1", data)
    col_row = np.loadtxt(folder / "static.txt")
    h = np.loadtxt(folder / "H.txt")
    xy = _samples(data, "zara1")
    for outline in (
        loaded.registration.apply(scenes.pixels_to_world(h, col_row)),  # (col, row) read as (row, col)
        scenes.pixels_to_world(h, col_row[:, ::-1]),  # the obsmat frame taken for the benchmark's
    ):
        wall = Wall(type="wall", points=tuple(map(tuple, outline)), thickness_m=scenes.WALL_THICKNESS_M)
        assert _inside([wall], xy).mean() > 0.02


def test_zara01_keeps_its_car_and_drops_zara02s_front_from_its_map_xml():
    # its map.xml holds both; the front lands off zara01's image, beyond the tracks
    loaded = scenes.load("zara1", require_data_dir())
    walls = [np.array(o.points) for o in loaded.obstacles]
    assert len(walls) == 2  # the shop outline (static.txt) and the car (3 segments)
    car = walls[1]
    assert len(car) == 4 and (car >= loaded.extent[0] - 0.5).all() and (car <= loaded.extent[1] + 0.5).all()


def _scene_scenario(tmp_path: Path, **extra) -> tuple[scenario.Scenario, Path]:
    text = {
        "version": 1,
        "name": "eth_walls",
        "timeout_s": 1.0,
        # facing the south wall: at x = 5 its centre line is at y = -0.646 (map.xml's first line)
        "robot": {"start": {"x": 5.0, "y": 2.0, "yaw_rad": -math.pi / 2}},
        "goal": {"x": 5.0, "y": 4.0},
        "scene": "eth",
        "lidar": {"noise_sigma_m": 0.0},
        "planner": {"name": "constant"},
        **extra,
    }
    import yaml

    path = tmp_path / "eth_walls.yaml"
    path.write_text(yaml.safe_dump(text))
    return scenario.load(path)


def test_the_scene_is_in_the_physics_the_lidar_and_the_static_map(tmp_path):
    data = require_data_dir()
    sc, path = _scene_scenario(tmp_path)
    ep = Episode.build(sc, path, data)
    assert ep.scenario.scene is None and len(ep.scenario.obstacles) == len(scenes.load("eth", data).obstacles)
    mujoco.mj_forward(ep.world.model, ep.world.data)
    ranges = ep.lidar.scan()
    forward = ranges[np.argmin(np.abs(ep.lidar.angles_in_base_rad))]  # the robot's forward: at the wall, -y
    # the wall's face: its centre line at x = 5 plus half the thickness; the lidar sits ahead of the
    # base centre by its mounting offset (facing -y, ahead is -y)
    a, b = np.array([-0.793, -0.595]), np.array([14.167, -0.727])
    centre_y = a[1] + (5.0 - a[0]) / (b[0] - a[0]) * (b[1] - a[1])
    lidar_y = 2.0 - ep.lidar.position_in_base_m[0]
    slope = math.atan2(b[1] - a[1], b[0] - a[0])
    face = centre_y + scenes.WALL_THICKNESS_M / 2 / math.cos(slope)
    assert forward == pytest.approx(lidar_y - face, abs=2e-3)
    grid = staticmap.from_scenario(ep.scenario)
    cell = np.floor((np.array([5.0, centre_y]) - np.asarray(grid.origin_xy)) / grid.resolution_m).astype(int)
    assert grid.occupied[cell[1], cell[0]] and not grid.occupied[int(cell[1] + 1.0 / grid.resolution_m), cell[0]]


def test_the_scene_moves_with_the_people_offset(tmp_path):
    data = require_data_dir()
    people = {"dataset": "eth/test/biwi_eth.txt", "offset": {"x": 10.0, "y": -2.0, "yaw_rad": math.pi / 2}}
    sc, path = _scene_scenario(tmp_path, people=people, robot={"start": {"x": 1.0, "y": 1.0}}, goal={"x": 2, "y": 1})
    resolved = scenes.resolve(sc, path, data)
    first = scenes.load("eth", data).obstacles[0].points[0]
    # R(pi/2) (x, y) + (10, -2) = (10 - y, x - 2)
    assert resolved.obstacles[0].points[0] == pytest.approx((10.0 - first[1], first[0] - 2.0), abs=1e-9)


def test_scene_errors_name_the_scene(tmp_path):
    sc, path = _scene_scenario(tmp_path)
    with pytest.raises(scenario.DataDirError, match="scene 'eth' needs the ETH/UCY data directory"):
        scenes.resolve(sc, path, None)
    with pytest.raises(scenario.DataDirError, match="scene 'eth' needs eth/test/biwi_eth.txt"):
        scenes.resolve(sc, path, tmp_path)
    data = require_data_dir()
    # in the wall, 0.1 m from its faces: with 0.1 m tolerance, the chassis (0.178 m) cannot reach it
    inside = sc.model_copy(update={"goal": sc.goal.model_copy(update={"x": 5.0, "y": -0.65, "tolerance_m": 0.1})})
    with pytest.raises(scenario.ScenarioError, match=r"goal: .*\(scene eth\.0, a wall\)"):
        scenes.resolve(inside, path, data)
    with pytest.raises(scenario.ScenarioError, match=r"eth_walls.yaml:\d+:\d+: scene: .*'eth', 'hotel'"):
        _scene_scenario(tmp_path, scene="univ")  # UCY's univ has no obstacle map


@pytest.mark.parametrize("name", ["eth", "hotel", "zara02"])
def test_the_shipped_scene_scenarios_check(name, capsys):
    from twin import cli

    data = require_data_dir()
    assert cli.main(["check", str(REPO / "scenarios" / f"{name}.yaml"), "--data-dir", str(data)]) == 0
    assert capsys.readouterr().out.strip().endswith(": ok")
    sc, path = scenario.load(REPO / "scenarios" / f"{name}.yaml")
    assert sc.scene is not None and scenes.resolve(sc, path, data).obstacles


def test_without_a_data_dir_check_says_the_scene_was_not_checked(capsys, monkeypatch):
    from twin import cli

    monkeypatch.delenv("TWIN_DATA", raising=False)
    assert cli.main(["check", str(REPO / "scenarios" / "eth.yaml")]) == 0
    assert "people.dataset and scene not checked" in capsys.readouterr().out


def test_pose2d_is_what_scenes_move_by():
    # the people's offset is a Pose2D: the same class moves the obstacles
    assert scenes._moved(
        Cylinder(type="cylinder", center=(1.0, 0.0), radius_m=0.2), Pose2D(yaw_rad=math.pi)
    ).center == (
        pytest.approx(-1.0),
        pytest.approx(0.0, abs=1e-12),
    )


def test_a_scene_needs_its_own_recordings_people(tmp_path):
    people = {"dataset": "hotel/test/biwi_hotel.txt"}
    sc, path = _scene_scenario(tmp_path, people=people)
    with pytest.raises(scenario.ScenarioError, match=r"scene 'eth': its obstacles are in the frame of biwi_eth.txt"):
        scenes.resolve(sc, path, require_data_dir())


def test_check_without_data_still_checks_a_people_file_of_ones_own(tmp_path, capsys, monkeypatch):
    from twin import cli

    monkeypatch.delenv("TWIN_DATA", raising=False)
    (tmp_path / "crowd.txt").write_text("0 1 5.0 3.0\n10 1 5.5 3.0\n")
    sc_text = {"people": {"file": "crowd.txt", "start_s": 1000.0}}
    _, path = _scene_scenario(tmp_path, **sc_text)
    assert cli.main(["check", str(path)]) == 2  # start_s past the end of the file, scene or not
    assert "start_s" in capsys.readouterr().err


def test_the_run_writes_what_ran_with_the_scenes_walls(tmp_path):
    from twin import cli

    data = require_data_dir()
    _, path = _scene_scenario(tmp_path)
    assert (
        cli.main(
            ["run", str(path), "--no-progress", "--no-log", "--out", str(tmp_path / "out"), "--data-dir", str(data)]
        )
        == 0
    )
    import yaml

    ran = yaml.safe_load((tmp_path / "out" / "scenario.resolved.yaml").read_text())
    assert ran["scene"] is None and len(ran["obstacles"]) == len(scenes.load("eth", data).obstacles)
    # as a scenario (less its provenance keys) it runs without the data directory: the walls are in it
    (tmp_path / "again.yaml").write_text(
        yaml.safe_dump({k: v for k, v in ran.items() if k not in ("source", "sha256")})
    )
    again, again_path = scenario.load(tmp_path / "again.yaml")
    assert scenes.resolve(again, again_path, None) is again
