"""ROS map_server maps (twin/rosmap.py): reading by hand-made images, boxes, obstacles of type map,
`twin map export` and its round trip, and errors naming the file, line and field."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from tests.helpers import REPO, write_scenario
from twin import rosmap, scenario, scenes, staticmap
from twin.episode import Episode


def _pgm(path: Path, pixels: np.ndarray) -> None:
    rows, cols = pixels.shape
    path.write_bytes(f"P5\n{cols} {rows}\n255\n".encode() + pixels.astype(np.uint8).tobytes())


def _map(folder: Path, pixels: np.ndarray, **fields) -> Path:
    _pgm(folder / "m.pgm", pixels)
    doc = {"image": "m.pgm", "resolution": 0.5, "origin": [1.0, 2.0, 0.0], **fields}
    (folder / "m.yaml").write_text(yaml.safe_dump(doc))
    return folder / "m.yaml"


def test_reading_follows_map_servers_trinary_rule_and_row_order(tmp_path):
    # grey 0 is occupancy 1 (occupied), 254 about 0.004 (free), 128 about 0.5 (unknown: neither);
    # image row 0 is the top of the map, so it is the last row here
    pixels = np.array([[0, 254, 128], [254, 254, 0]])
    m = rosmap.read(_map(tmp_path, pixels))
    np.testing.assert_array_equal(m.occupied, [[False, False, True], [True, False, False]])
    assert (m.resolution_m, m.origin_xy, m.origin_yaw_rad) == (0.5, (1.0, 2.0), 0.0)
    negated = rosmap.read(_map(tmp_path, pixels, negate=1))  # white is occupied
    np.testing.assert_array_equal(negated.occupied, [[True, True, False], [False, True, False]])
    strict = rosmap.read(_map(tmp_path, pixels, occupied_thresh=0.4, free_thresh=0.1))  # 128 now occupied
    np.testing.assert_array_equal(strict.occupied, [[False, False, True], [True, False, True]])


def test_boxes_merge_runs_and_stack_equal_rows(tmp_path):
    # an L: a 3-cell bar on the bottom row, and the first column up 3 rows; 0.5 m cells from (1, 2)
    pixels = np.full((3, 3), 254)
    pixels[:, 0] = 0  # column 0, all rows
    pixels[2, :] = 0  # bottom row (the image's last)
    got = sorted(rosmap.boxes(rosmap.read(_map(tmp_path, pixels))))
    shrink = 2 * rosmap.SHRINK_M
    # the bottom row is one run of 3 cells: centre (1 + 0.75, 2 + 0.25), 1.5 x 0.5 m
    # the upper two rows repeat the run of column 0: one box of 0.5 x 1.0 m, centre (1.25, 2.5 + 0.5)
    want = sorted([((1.75, 2.25), (1.5 - shrink, 0.5 - shrink), 0.0), ((1.25, 3.0), (0.5 - shrink, 1.0 - shrink), 0.0)])
    for (c, size, yaw), (wc, wsize, wyaw) in zip(got, want, strict=True):
        assert c == pytest.approx(wc) and size == pytest.approx(wsize, abs=1e-12) and yaw == wyaw


def test_the_origin_yaw_turns_the_boxes_about_the_lower_left_corner(tmp_path):
    pixels = np.array([[0]])  # one occupied cell, centre (0.25, 0.25) in the map's frame
    ((centre, _, yaw),) = rosmap.boxes(rosmap.read(_map(tmp_path, pixels, origin=[1.0, 2.0, math.pi / 2])))
    assert centre == pytest.approx((1.0 - 0.25, 2.0 + 0.25)) and yaw == pytest.approx(math.pi / 2)


WORLD = """\
version: 1
name: rooms
timeout_s: 1.0
robot:
  start: {x: 0.0, y: 0.0}
goal: {x: 4.0, y: 0.0}
obstacles:
  - {type: wall, points: [[-1.0, 1.5], [5.0, 1.5], [5.0, -1.5]], thickness_m: 0.15}
  - {type: box, center: [2.0, -1.0], size: [0.6, 0.3], yaw_rad: 0.4}
  - {type: cylinder, center: [3.0, 0.8], radius_m: 0.25}
planner: {name: constant}
"""


def _twin(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "twin.cli", *args], capture_output=True, text=True, cwd=REPO)


def _cells(grid) -> set[tuple[int, int]]:
    """Occupied cells as world lattice indices (origins are whole multiples of the resolution)."""
    rows, cols = np.nonzero(grid.occupied)
    base = np.round(np.asarray(grid.origin_xy) / grid.resolution_m).astype(int)
    return set(zip((cols + base[0]).tolist(), (rows + base[1]).tolist()))


def test_export_then_import_gives_back_every_cell(tmp_path):
    path = write_scenario(tmp_path, WORLD)
    r = _twin("map", "export", str(path), "-o", str(tmp_path / "out" / "rooms.yaml"))
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "rooms.pgm").is_file() and "rooms.yaml" in r.stdout
    exported = yaml.safe_load((tmp_path / "out" / "rooms.yaml").read_text())
    assert exported["image"] == "rooms.pgm" and exported["mode"] == "trinary" and exported["negate"] == 0
    original = staticmap.from_scenario(scenario.load(path)[0])
    imported_path = write_scenario(
        tmp_path,
        WORLD.split("obstacles:")[0] + "obstacles:\n  - {type: map, file: out/rooms.yaml, height_m: 0.8}\n"
        "planner: {name: constant}\n",
        name="imported",
    )
    sc, p = scenario.load(imported_path)
    resolved = scenes.resolve(sc, p, None)
    assert all(o.type == "box" and o.height_m == 0.8 for o in resolved.obstacles)
    assert len(resolved.obstacles) < original.occupied.sum() / 5  # merged, not one box per cell
    assert _cells(staticmap.from_scenario(resolved)) == _cells(original)


def test_a_map_obstacle_is_in_the_physics_and_the_lidar(tmp_path):
    # a map with one occupied column 2 m ahead of the robot: the forward beam returns at its face
    pixels = np.full((8, 8), 254)
    pixels[:, 6] = 0  # x from origin -1.0 + 6 * 0.5 = 2.0 to 2.5
    _map(tmp_path, pixels, origin=[-1.0, -2.0, 0.0])
    text = WORLD.split("obstacles:")[0].replace("goal: {x: 4.0, y: 0.0}", "goal: {x: 1.0, y: 1.0}")
    text += "obstacles:\n  - {type: map, file: m.yaml}\nlidar: {noise_sigma_m: 0.0}\nplanner: {name: constant}\n"
    path = write_scenario(tmp_path, text)
    sc, p = scenario.load(path)
    ep = Episode.build(sc, p, None)
    import mujoco

    mujoco.mj_forward(ep.world.model, ep.world.data)
    ranges = ep.lidar.scan()
    forward = ranges[np.argmin(np.abs(ep.lidar.angles_in_base_rad))]
    assert forward == pytest.approx(2.0 + rosmap.SHRINK_M - ep.lidar.position_in_base_m[0], abs=1e-3)


def test_bad_maps_are_named_by_file_line_and_field(tmp_path):
    path = _map(tmp_path, np.zeros((2, 2)))
    text = path.read_text().replace("resolution: 0.5", "resolution: -0.5")
    path.write_text(text)
    line = next(i for i, t in enumerate(text.splitlines(), 1) if t.startswith("resolution"))
    with pytest.raises(rosmap.MapError, match=rf"m.yaml:{line}:\d+: resolution: -0.5 must be at least 0.001"):
        rosmap.read(path)
    path.write_text(text.replace("resolution: -0.5", "resolution: 0.5").replace("image: m.pgm", "image: gone.pgm"))
    with pytest.raises(rosmap.MapError, match=r"m.yaml:\d+:\d+: image: .*gone.pgm not found"):
        rosmap.read(path)
    path.write_text(path.read_text().replace("image: gone.pgm", "image: m.pgm") + "colour: red\n")
    with pytest.raises(rosmap.MapError, match=r"colour: unknown field"):
        rosmap.read(path)
    (tmp_path / "m.pgm").write_text("not an image")
    path.write_text(path.read_text().replace("colour: red\n", ""))
    with pytest.raises(rosmap.MapError, match="image: .* is not an image"):
        rosmap.read(path)
    # through a scenario: `twin check` names the scenario's field and the map's, exit 2
    scen = write_scenario(tmp_path, WORLD.split("obstacles:")[0] + "obstacles:\n  - {type: map, file: m.yaml}\n")
    r = _twin("check", str(scen))
    assert r.returncode == 2 and "obstacles.0.file: " in r.stderr and "m.yaml" in r.stderr


def test_export_errors(tmp_path):
    bare = write_scenario(tmp_path, WORLD.split("obstacles:")[0])
    r = _twin("map", "export", str(bare), "-o", str(tmp_path / "m.yaml"))
    assert r.returncode == 2 and "no obstacles" in r.stderr and not (tmp_path / "m.yaml").exists()
    r = _twin("map", "export", str(write_scenario(tmp_path, WORLD)), "-o", str(tmp_path / "m.png"))
    assert r.returncode == 2 and "YAML" in r.stderr


def test_maps_too_large_too_fine_or_too_deep_are_refused_before_decoding(tmp_path):
    path = _map(tmp_path, np.zeros((2, 2)))
    # a header claiming 5000 x 5000 pixels (25 million, over the cap) with no pixel data behind it
    (tmp_path / "m.pgm").write_bytes(b"P5\n5000 5000\n255\n")
    with pytest.raises(rosmap.MapError, match=r"image: .*5000 x 5000 pixels, more than 16000000"):
        rosmap.read(path)
    # 16 bits per pixel (maxval 65535): refused, not silently cut to 8 bits
    (tmp_path / "m.pgm").write_bytes(b"P5\n2 1\n65535\n" + np.array([10000, 60000], ">u2").tobytes())
    with pytest.raises(rosmap.MapError, match="pixel mode .*8 bits per channel"):
        rosmap.read(path)
    _pgm(tmp_path / "m.pgm", np.zeros((2, 2)))
    path.write_text(path.read_text().replace("resolution: 0.5", "resolution: 1.0e-07"))
    with pytest.raises(rosmap.MapError, match="resolution: 1e-07 must be at least 0.001"):
        rosmap.read(path)
    # negate as map_server also takes it, a boolean
    path.write_text(path.read_text().replace("resolution: 1.0e-07", "resolution: 0.5") + "negate: true\n")
    assert not rosmap.read(path).occupied.any()  # black is free when negated
