"""People's legged bodies: the gait formula by hand, the legs in MuJoCo, the lidar's two leg clusters,
contacts against the body's geometry, and the replayed centre kept exact."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from tests.helpers import write_people, write_scenario
from twin import body, names, scenario
from twin import world as world_mod
from twin.body import lowest_z
from twin.episode import Episode
from twin.people import PeopleState

H = 1.7  # the default height_m
LEG_M = (0.530 - 0.039) * H  # hip joint to ankle, Winter's fractions: 0.8347 m
HIP_Z = 0.530 * H  # 0.901 m
HIP_Y = (0.191 / 2 - 0.040) * H  # a leg's axis from the midline: 0.09435 m
V = 1.3  # m/s
L = math.sqrt(60 * 0.0064 * V)  # step length: 0.70654 m


def test_step_length_and_cadence_follow_the_walking_ratio() -> None:
    # walking ratio 0.0064 m per step/min: at 1.3 m/s, L = sqrt(60 * 0.0064 * 1.3) = 0.70654 m and
    # C = 60 * 1.3 / 0.70654 = 110.4 steps/min; L / C is the ratio at every speed
    assert body.step_length_m(np.array(1.3)) == pytest.approx(0.706541, abs=1e-6)
    assert body.cadence_steps_per_min(np.array(1.3)) == pytest.approx(110.39, abs=0.01)
    v = np.array([0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(body.step_length_m(v) / body.cadence_steps_per_min(v), 0.0064)
    # standing (below 0.1 m/s): no step at all
    assert body.step_length_m(np.array([0.0, 0.09])).tolist() == [0.0, 0.0]
    assert body.cadence_steps_per_min(np.array([0.0])).tolist() == [0.0]


def _episode(tmp_path: Path, figure: str = "legged", tangible: bool = False, height_m: float = 1.7) -> Episode:
    # one person, on stage from t = 0; the tests pose them by hand
    write_people(tmp_path, [(f, 1, 0.0, 5.0) for f in range(0, 200, 10)])
    path = write_scenario(
        tmp_path,
        f"""
        version: 1
        name: legs
        timeout_s: 1
        goal: {{x: 1.0, y: 0.0}}
        lidar: {{noise_sigma_m: 0.0}}
        people: {{file: people.txt, tangible: {str(tangible).lower()}, body: {figure}, height_m: {height_m}}}
    """,
    )
    sc, p = scenario.load(path)
    return Episode.build(sc, p, None)


def _colliding_parts(ep: Episode) -> set[str]:
    m = ep.world.model
    return {part.name for part, g in zip(ep.world.figure.parts, ep.world.person_geoms[0]) if m.geom_contype[g]}


def test_parts_above_the_robot_cannot_touch_it_and_leave_the_contacts(tmp_path: Path) -> None:
    # the LoCoBot's highest colliding point is its tower box's top, 0.648 m; a part whose lowest point
    # stays 0.1 m above it (0.748 m) is left out of contacts. A 1.7 m person keeps their legs (down to
    # the floor): pelvis and torso start at 0.859 m, the arms (to the wrist, 0.485 H, less the arm's
    # radius 0.025 H) at 0.46 H = 0.782 m, the head higher. A 1.3 m person's arms come down to
    # 0.598 m and the pelvis and torso to 0.657 m: they stay too, the head (1.131 m) does not.
    ep = _episode(tmp_path, tangible=True)
    assert world_mod._robot_top_z(ep.world.model, ep.world.data, ep.world.robot_geoms) == pytest.approx(0.648, abs=1e-3)
    lows = {p.name: lowest_z(p) for p in ep.world.figure.parts}
    assert lows["arm_l"] == pytest.approx(0.782, abs=1e-3) and lows["pelvis"] == pytest.approx(0.859, abs=1e-3)
    assert _colliding_parts(ep) == {"leg_l", "leg_r"}
    short = _episode(tmp_path, tangible=True, height_m=1.3)
    assert _colliding_parts(short) == {"leg_l", "leg_r", "arm_l", "arm_r", "pelvis", "torso"}
    assert _colliding_parts(_episode(tmp_path, tangible=False)) == set()


def _walk(ep: Episode, start_xy: tuple[float, float], heading: float, distances: list[float]) -> None:
    """Pose the one person walking at V from start_xy along heading, through the given distances."""
    direction = np.array([math.cos(heading), math.sin(heading)])
    for d in distances:
        xy = np.array([start_xy]) + d * direction
        ep.bodies.apply(PeopleState(d / V, xy, V * direction[None], np.array([heading]), np.array([True])))
    mujoco.mj_forward(ep.world.model, ep.world.data)


def _leg(ep: Episode, side: str) -> tuple[np.ndarray, np.ndarray]:
    """A leg capsule's centre and axis (hip to ankle) in the world."""
    g = ep.world.model.geom(names.person_geom(0, f"leg_{side}")).id
    return ep.world.data.geom_xpos[g].copy(), -ep.world.data.geom_xmat[g].reshape(3, 3)[:, 2]


def test_legs_follow_the_gait_formula(tmp_path: Path) -> None:
    ep = _episode(tmp_path)
    # person 0's phase starts at 0 and advances pi * d / L: a quarter stride (d = L / 2) is mid-stride,
    # the left leg forward at asin(L / (2 * leg)) = 25.03 deg, the right one back as far
    _walk(ep, (0.0, 0.0), 0.0, [0.0, L / 2])
    theta = math.asin(L / (2 * LEG_M))
    assert math.degrees(theta) == pytest.approx(25.03, abs=0.01)
    for side, sign, y in (("l", 1.0, HIP_Y), ("r", -1.0, -HIP_Y)):
        center, axis = _leg(ep, side)
        np.testing.assert_allclose(axis, [sign * math.sin(theta), 0.0, -math.cos(theta)], atol=1e-12)
        hip = np.array([L / 2, y, HIP_Z])
        np.testing.assert_allclose(center, hip + LEG_M / 2 * axis, atol=1e-12)
    # the ankles are one step length apart, as the formula defines it
    ankles = [_leg(ep, s)[0] + LEG_M / 2 * _leg(ep, s)[1] for s in ("l", "r")]
    assert ankles[0][0] - ankles[1][0] == pytest.approx(L, abs=1e-12)

    # on along a heading of 90 deg, after 0.3 m more: phase pi/2 + pi * 0.3 / L; the swing is
    # theta * sin(phase) about the body's lateral axis, which now points along -x
    ep = _episode(tmp_path)
    _walk(ep, (1.0, 2.0), math.pi / 2, [0.0, L / 2, L / 2 + 0.3])
    swing = theta * math.sin(math.pi / 2 + math.pi * 0.3 / L)
    center, axis = _leg(ep, "l")
    np.testing.assert_allclose(axis, [0.0, math.sin(swing), -math.cos(swing)], atol=1e-12)
    np.testing.assert_allclose(center[:2], [1.0 - HIP_Y, 2.0 + L / 2 + 0.3 + LEG_M / 2 * math.sin(swing)], atol=1e-12)

    # standing still: legs straight down
    ep = _episode(tmp_path)
    ep.bodies.apply(PeopleState(0.0, np.array([[0.0, 0.0]]), np.zeros((1, 2)), np.zeros(1), np.array([True])))
    ep.bodies.apply(PeopleState(0.5, np.array([[0.02, 0.0]]), np.zeros((1, 2)), np.zeros(1), np.array([True])))
    mujoco.mj_forward(ep.world.model, ep.world.data)
    np.testing.assert_allclose(_leg(ep, "l")[1], [0.0, 0.0, -1.0], atol=1e-12)


def _clusters(ranges: np.ndarray, angles: np.ndarray, lidar_xy: np.ndarray, yaw: float) -> list[np.ndarray]:
    """Returns grouped into clusters: consecutive beams with hits, split where neighbours are > 3 cm apart."""
    hit = np.flatnonzero(np.isfinite(ranges))
    world = yaw + math.pi + angles[hit]
    pts = lidar_xy + ranges[hit, None] * np.stack([np.cos(world), np.sin(world)], axis=1)
    clusters, current = [], [pts[0]]
    for k in range(1, len(hit)):
        if hit[k] == hit[k - 1] + 1 and np.linalg.norm(pts[k] - pts[k - 1]) < 0.03:
            current.append(pts[k])
        else:
            clusters.append(np.array(current))
            current = [pts[k]]
    clusters.append(np.array(current))
    return clusters


def test_lidar_sees_two_legs_at_mid_stride_and_one_as_they_pass(tmp_path: Path) -> None:
    ep = _episode(tmp_path)
    m, d = ep.world.model, ep.world.data
    mujoco.mj_forward(m, d)
    lidar_xy = d.site_xpos[ep.world.lidar_site][:2].copy()
    scan_z = d.site_xpos[ep.world.lidar_site][2]
    assert scan_z == pytest.approx(0.637, abs=0.01)
    # the person walks along +x, 2.5 m to the lidar's side: their legs swing across the line of sight
    start = (lidar_xy[0] - L / 2, lidar_xy[1] + 2.5)
    _walk(ep, start, 0.0, [0.0, L / 2])  # mid-stride, straight across from the lidar
    mid = _clusters(ep.lidar.scan(), ep.lidar.angles_rad, lidar_xy, 0.0)
    assert len(mid) == 2
    # each cluster is a leg's section at the scan height, (hip_z - scan_z) tan(theta) = 0.123 m
    # before or behind the hip; the surface facing the lidar lies a leg radius nearer
    theta = math.asin(L / (2 * LEG_M))
    offset = (HIP_Z - scan_z) * math.tan(theta)
    xs = sorted(float(np.mean(c[:, 0])) for c in mid)
    assert xs[1] - xs[0] == pytest.approx(2 * offset, abs=0.02)
    ep2 = _episode(tmp_path)
    _walk(ep2, (start[0] - L / 2, start[1]), 0.0, [0.0, L / 2, L])  # a step on, across: the legs pass
    passing = _clusters(ep2.lidar.scan(), ep2.lidar.angles_rad, lidar_xy, 0.0)
    assert len(passing) == 1
    # one leg's width (2 x 0.068 m) seen, the other leg hidden behind it
    width = np.ptp(passing[0][:, 0])
    assert width == pytest.approx(2 * 0.040 * H, abs=0.03)
    # and nothing else: every return lies on a leg's section at the scan height, an ellipse whose
    # half-axes are the leg radius and the radius / cos(swing) along the walk
    r = 0.040 * H
    for episode, clusters, swing in ((ep, mid, theta), (ep2, passing, 0.0)):
        sections = []
        for side in ("l", "r"):
            center, axis = _leg(episode, side)
            sections.append((center + (scan_z - center[2]) / axis[2] * axis)[:2])
        for c in clusters:
            for p in c:
                on = min(((p[0] - x) * math.cos(swing) / r) ** 2 + ((p[1] - y) / r) ** 2 for x, y in sections)
                assert on == pytest.approx(1.0, abs=1e-6)


def test_contact_is_the_bodys_geometry_not_a_disc(tmp_path: Path) -> None:
    # behind the robot (which faces +x), facing it, the centre 0.30 m from the base centre: a 0.2 m
    # capsule overlaps the 0.178 m chassis (contact below 0.3613 m, tests/test_metrics.py); a person
    # standing upright keeps 0.30 - 0.178 - 0.068 = 0.054 m of air between their legs and it
    here, seen = np.array([[-0.30, 0.0]]), np.array([True])
    standing = PeopleState(0.0, here, np.zeros((1, 2)), np.zeros(1), seen)
    for figure, touching in (("capsule", True), ("legged", False)):
        ep = _episode(tmp_path, figure)
        ep.bodies.apply(standing)
        mujoco.mj_forward(ep.world.model, ep.world.data)
        assert ep.metrics.touching(np.zeros(2), here, seen, ep.world.data).tolist() == [touching]
    # the same place at mid-stride, walking toward it: the forward foot swings 0.35 m ahead, into it
    ep = _episode(tmp_path)
    _walk(ep, (-0.30 - L / 2, 0.0), 0.0, [0.0, L / 2])
    assert ep.metrics.touching(np.zeros(2), here, seen, ep.world.data).tolist() == [True]
    # tangible, the physics has that contact too: the collision pass finds the swung leg, which lies
    # outside the bounding volumes the compiler built around the leg hanging straight down
    for centre in (-0.30, -0.45):
        ep = _episode(tmp_path, tangible=True)
        _walk(ep, (centre - L / 2, 0.0), 0.0, [0.0, L / 2])
        d, m = ep.world.data, ep.world.model
        legs = {m.geom(names.person_geom(0, side)).id for side in ("leg_l", "leg_r")}
        robot = set(ep.world.robot_geoms.tolist())
        pairs = {(int(c.geom1), int(c.geom2)) for c in d.contact[: d.ncon]}
        assert any({a, b} & legs and {a, b} & robot for a, b in pairs), (centre, pairs)


def test_replayed_centre_stays_exact(tmp_path: Path) -> None:
    # two people walking a zigzag (turns at every sample); the torso body, the person's centre, is
    # the replayed position at every control step, to 1e-9 m
    rows = []
    for k in range(0, 30):
        rows.append((10 * k, 1, 0.5 * k, 2.0 + 0.3 * (k % 2)))
        rows.append((10 * k, 2, 8.0 - 0.45 * k, -1.5 - 0.2 * (k % 3)))
    write_people(tmp_path, rows)
    path = write_scenario(
        tmp_path,
        """
        version: 1
        name: centre
        timeout_s: 5
        goal: {x: 9.0, y: 0.0}
        people: {file: people.txt, tangible: false}
    """,
    )
    sc, p = scenario.load(path)
    ep = Episode.build(sc, p, None)
    torso = [ep.world.model.body(names.person_body(i)).id for i in range(2)]
    worst = []

    def check(view) -> None:
        xy = view.world.data.xpos[torso][:, :2]
        worst.append(float(np.max(np.abs(xy - ep.replay.state(view.t_s).xy))))

    ep.run(step_observers=(check,))
    assert len(worst) == 51 and max(worst) <= 1e-9


def test_only_people_within_reach_of_the_robot_swing_their_legs_between_control_steps(tmp_path: Path) -> None:
    # the same walker 0.1 s on (0.13 m): judged near a point 1.0 m ahead of where they start (1.0 - 0.13
    # = 0.87 m <= 0.9 m) and not near one 1.1 m ahead (0.97 m): within the interval the near one's legs
    # swing halfway, the far one's keep their start pose; both end exactly at the end state
    s0 = PeopleState(0.0, np.array([[0.0, 0.0]]), np.array([[V, 0.0]]), np.array([0.0]), np.array([True]))
    s1 = PeopleState(0.1, np.array([[0.13, 0.0]]), np.array([[V, 0.0]]), np.array([0.0]), np.array([True]))
    poses = {}
    for name, point in (("near", (1.0, 0.0)), ("far", (1.1, 0.0))):
        ep = _episode(tmp_path, tangible=True)
        m = ep.world.model
        legs = [m.geom(names.person_geom(0, part)).id for part in ("leg_l", "leg_r")]
        ep.bodies.apply(s0)
        q0 = m.geom_quat[legs].copy()
        near = ep.bodies.near(s0, s1, np.array(point), 0.9)
        assert near.tolist() == [name == "near"]
        ep.bodies.begin_interval(s0, s1, np.array([0.5, 1.0]), near)
        ep.bodies.place(0)
        poses[name] = (q0, m.geom_quat[legs].copy())
        ep.bodies.place(1)
        poses[name + "_end"] = m.geom_quat[legs].copy()
    q0, mid = poses["far"]
    assert np.array_equal(mid, q0)
    q0, mid = poses["near"]
    assert not np.allclose(mid, q0)
    assert np.array_equal(poses["near_end"], poses["far_end"]) and not np.allclose(poses["far_end"], q0)


def test_within_a_control_interval_the_body_turns_and_the_legs_swing_halfway(tmp_path: Path) -> None:
    # two states 0.1 s apart of a person walking at V along +x and turning from 0 to 0.2 rad; halfway
    # through the interval the body stands at the midpoint, turned by the normalised mean of the two
    # yaw quaternions (0.1 rad exactly: the two are symmetric about it), and each leg's geom pose is
    # the normalised mean of its two quaternions, its centre the mean of its two centres; the arms,
    # which cannot reach the robot (lowest 0.78 m, its top 0.648 m), keep their start pose to the end
    ep = _episode(tmp_path, tangible=True)
    m, d = ep.world.model, ep.world.data
    s0 = PeopleState(0.0, np.array([[0.0, 0.0]]), np.array([[V, 0.0]]), np.array([0.0]), np.array([True]))
    s1 = PeopleState(0.1, np.array([[0.13, 0.0]]), np.array([[V, 0.0]]), np.array([0.2]), np.array([True]))
    legs = [m.geom(names.person_geom(0, part)).id for part in ("leg_l", "leg_r", "arm_l", "arm_r")]
    ep.bodies.apply(s0)
    q0, c0 = m.geom_quat[legs].copy(), m.geom_pos[legs].copy()
    body_q0 = d.mocap_quat[ep.world.person_mocap[0]].copy()
    ep.bodies.apply(s1)
    q1, c1 = m.geom_quat[legs].copy(), m.geom_pos[legs].copy()
    body_q1 = d.mocap_quat[ep.world.person_mocap[0]].copy()
    assert not np.allclose(q0, q1)  # the legs moved on (phase + pi * 0.13 / L)

    ep = _episode(tmp_path, tangible=True)
    m, d = ep.world.model, ep.world.data
    ep.bodies.apply(s0)
    ep.bodies.begin_interval(s0, s1, np.array([0.5, 1.0]))
    ep.bodies.place(0)
    np.testing.assert_allclose(d.mocap_pos[ep.world.person_mocap[0]], [0.065, 0.0, 0.0], atol=1e-15)
    mean = (q0 + q1) / np.linalg.norm(q0 + q1, axis=1, keepdims=True)
    np.testing.assert_allclose(m.geom_quat[legs[:2]], mean[:2], atol=1e-15)
    np.testing.assert_allclose(m.geom_pos[legs[:2]], (c0[:2] + c1[:2]) / 2, atol=1e-15)
    assert np.array_equal(m.geom_quat[legs[2:]], q0[2:]) and np.array_equal(m.geom_pos[legs[2:]], c0[2:])
    assert not np.allclose(q0[2:], q1[2:])  # the arms swing between the two states
    body = (body_q0 + body_q1) / np.linalg.norm(body_q0 + body_q1)
    np.testing.assert_allclose(d.mocap_quat[ep.world.person_mocap[0]], body, atol=1e-15)
    # the body's heading lags the motion's (0.25 s): after 0.1 s it has turned 0.2 (1 - exp(-0.4)) rad
    yaw1 = 2 * math.atan2(body_q1[3], body_q1[0])
    assert yaw1 == pytest.approx(0.2 * (1 - math.exp(-0.4)), abs=1e-12)
    # at the end, exactly the end state's pose
    ep.bodies.place(1)
    np.testing.assert_array_equal(m.geom_quat[legs], q1)
    np.testing.assert_array_equal(m.geom_pos[legs], c1)

    # someone who comes on stage during the interval stays parked until its end
    ep = _episode(tmp_path, tangible=True)
    hidden = PeopleState(0.0, np.array([[0.0, 0.0]]), np.zeros((1, 2)), np.array([0.0]), np.array([False]))
    ep.bodies.apply(hidden)
    ep.bodies.begin_interval(hidden, s1, np.array([0.5, 1.0]))
    ep.bodies.place(0)
    assert ep.world.data.mocap_pos[ep.world.person_mocap[0]][0] > 1e3
    ep.bodies.place(1)
    np.testing.assert_allclose(ep.world.data.mocap_pos[ep.world.person_mocap[0]], [0.13, 0.0, 0.0])
