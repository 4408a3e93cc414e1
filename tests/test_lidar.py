"""Lidar geometry by hand: a wall and a person at known places, no-hit beams, never the robot itself."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from tests.helpers import write_people, write_scenario
from twin import scenario
from twin.episode import Episode

# The lidar sits 0.098 m behind the base centre, yawed by pi (the lidar link of the Interbotix
# LoCoBot URDF, see assets/locobot/README.md), so its beam at lidar angle a points along world
# angle yaw + pi + a, and beam 0 (a = -pi) looks straight ahead.
LIDAR_BACK_M = 0.098


def _episode(tmp_path: Path, extra: str = "", yaw: float = 0.0, noise: float = 0.0) -> Episode:
    path = write_scenario(
        tmp_path,
        f"""
        version: 1
        name: lidar
        timeout_s: 1
        robot: {{start: {{x: 0.0, y: 0.0, yaw_rad: {yaw}}}}}
        goal: {{x: 1.0, y: 0.0}}
        lidar: {{noise_sigma_m: {noise}}}
    """
        + extra,
    )
    sc, p = scenario.load(path)
    ep = Episode.build(sc, p, None)
    if ep.bodies is not None:
        ep.bodies.apply(ep.replay.state(0.0))
    mujoco.mj_forward(ep.world.model, ep.world.data)
    return ep


def test_empty_world_gives_inf_everywhere_and_never_the_robot(tmp_path: Path) -> None:
    ep = _episode(tmp_path)
    ranges = ep.lidar.scan()
    assert ranges.shape == (800,)
    assert np.all(ranges == math.inf)  # no return at all: not even the robot's own tower or arm


def test_wall_ahead_at_known_distance(tmp_path: Path) -> None:
    # wall face at x = 3.0 - 0.1 = 2.9; the lidar is at x = -0.098, so straight ahead = 2.998 m,
    # and a beam at world angle theta sees 2.998 / cos(theta) while it still hits the 10 m wide face
    ep = _episode(
        tmp_path,
        """
        obstacles:
          - {type: box, center: [3.0, 0.0], size: [0.2, 10.0], height_m: 1.5}
    """,
    )
    ranges = ep.lidar.scan()
    world_angle = ep.lidar.angles_in_base_rad  # robot yaw is 0
    front = np.abs(world_angle) < math.radians(45)
    expected = (2.9 + LIDAR_BACK_M) / np.cos(world_angle[front])
    np.testing.assert_allclose(ranges[front], expected, atol=1e-9)
    assert ranges[0] == pytest.approx(2.9 + LIDAR_BACK_M, abs=1e-9)
    assert np.all(np.isinf(ranges[np.abs(world_angle) > math.radians(100)]))


def test_wall_seen_from_a_yawed_robot(tmp_path: Path) -> None:
    # robot yawed by +30 degrees; the wall is still at x = 2.9 in the world. The lidar centre is at
    # (-0.098 cos 30, -0.098 sin 30); a beam at world angle 0 travels 2.9 + 0.098 cos 30 to the face.
    yaw = math.radians(30)
    ep = _episode(
        tmp_path,
        """
        obstacles:
          - {type: box, center: [3.0, 0.0], size: [0.2, 10.0], height_m: 1.5}
    """,
        yaw=yaw,
    )
    ranges = ep.lidar.scan()
    world = (ep.lidar.angles_in_base_rad + yaw + math.pi) % (2 * math.pi) - math.pi
    i = int(np.argmin(np.abs(world)))
    expected = (2.9 + LIDAR_BACK_M * math.cos(yaw)) / math.cos(world[i])
    assert ranges[i] == pytest.approx(expected, abs=1e-9)


def test_person_capsule_behind_the_robot(tmp_path: Path) -> None:
    # a person standing at (-3, 0) for the whole recording; the lidar at x = -0.098 looks backwards
    # along its own 0 angle: range = 3 - 0.098 - 0.2 (capsule radius) = 2.702 m
    write_people(tmp_path, [(f, 1, -3.0, 0.0) for f in range(0, 200, 10)])
    ep = _episode(
        tmp_path,
        """
        people: {file: people.txt, tangible: false, body: capsule}
    """,
    )
    ranges = ep.lidar.scan()
    back = int(np.argmin(np.abs(ep.lidar.angles_rad)))  # lidar angle 0 = backwards
    assert ep.lidar.angles_rad[back] == 0.0
    assert ranges[back] == pytest.approx(3.0 - LIDAR_BACK_M - 0.2, abs=1e-9)
    # the capsule subtends asin(0.2 / 2.902) on either side: beams outside that see nothing
    half_width = math.asin(0.2 / (3.0 - LIDAR_BACK_M))
    seen = np.isfinite(ranges)
    assert np.all(np.abs(ep.lidar.angles_rad[seen]) <= half_width + 1e-9)
    assert seen.sum() >= 2


def test_off_stage_person_is_not_seen(tmp_path: Path) -> None:
    # dataset time starts at the file's first frame (0, person 2 far away); person 1's recording
    # starts at frame 100 (4 s): at t = 0 they are off stage, invisible to the lidar
    rows = [(f, 2, 50.0, 50.0) for f in range(0, 200, 10)] + [(f, 1, -3.0, 0.0) for f in range(100, 200, 10)]
    write_people(tmp_path, sorted(rows))
    ep = _episode(
        tmp_path,
        """
        people: {file: people.txt}
    """,
    )
    assert np.all(np.isinf(ep.lidar.scan()))


def test_noise_is_gaussian_and_seeded(tmp_path: Path) -> None:
    extra = """
        obstacles:
          - {type: wall, points: [[-4, -4], [4, -4], [4, 4], [-4, 4], [-4, -4]], height_m: 2.0}
    """
    clean = _episode(tmp_path, extra).lidar.scan()
    a = _episode(tmp_path, extra, noise=0.01).lidar.scan()
    b = _episode(tmp_path, extra, noise=0.01).lidar.scan()
    np.testing.assert_array_equal(a, b)  # same seed, same noise
    err = a - clean
    assert np.all(np.isfinite(clean))
    assert abs(err.mean()) < 3 * 0.01 / math.sqrt(800)
    assert err.std() == pytest.approx(0.01, rel=0.1)
