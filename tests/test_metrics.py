"""Metrics by hand: distances, thresholds, termination, path length."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from twin.metrics import EpisodeMetrics

# A robot like the LoCoBot's footprint: a chassis cylinder r 0.178 m at the origin and a box
# reaching 0.2173 m forward (the arm box), so its footprint radius is 0.227 m; three people as
# mocap capsules r 0.2 m (as twin.world builds them), placed by `_place`.
_XML = """
<mujoco>
  <worldbody>
    <body name="robot">
      <geom name="chassis" type="cylinder" size="0.178 0.05" pos="0 0 0.07"/>
      <geom name="arm" type="box" size="0.105 0.045 0.08" pos="0.1123 0 0.21"/>
    </body>
    <body name="p0" mocap="true" pos="0 0 0.85"><geom type="capsule" size="0.2 0.65"
      contype="0" conaffinity="0"/></body>
    <body name="p1" mocap="true" pos="0 0 0.85"><geom type="capsule" size="0.2 0.65"
      contype="0" conaffinity="0"/></body>
    <body name="p2" mocap="true" pos="0 0 0.85"><geom type="capsule" size="0.2 0.65"
      contype="0" conaffinity="0"/></body>
  </worldbody>
</mujoco>
"""
_MODEL = mujoco.MjModel.from_xml_string(_XML)
_DATA = mujoco.MjData(_MODEL)


def _place(people_xy: np.ndarray) -> mujoco.MjData:
    _DATA.mocap_pos[: len(people_xy), :2] = people_xy
    mujoco.mj_kinematics(_MODEL, _DATA)
    return _DATA


def _metrics() -> EpisodeMetrics:
    none = np.zeros(0, np.int64)
    return EpisodeMetrics(
        goal_xy=np.array([5.0, 0.0]),
        goal_tolerance_m=0.3,
        timeout_s=10.0,
        robot_radius_m=0.2266,
        person_reach_m=0.2,
        model=_MODEL,
        robot_geoms=np.array([0, 1]),
        person_geoms=np.array([[2], [3], [4]]),
        obstacle_geoms=none,
    )


def test_centre_distance_thresholds_and_contact() -> None:
    m = _metrics()
    people = np.array([[0.0, 0.35], [3.0, 0.0], [0.0, 0.25]])
    # t = 0: person 0 beside the chassis at 0.35 m: touching (below 0.3613 m, see below); above 0.31;
    # person 2 hidden
    assert m.update(0.0, np.zeros(2), 0.0, people, np.array([True, True, False]), _place(people)) is None
    s = m.summary()
    assert s["person_contact"] and not s["collision_031"] and not s["collision_021"]
    assert s["first_person_contact_s"] == 0.0
    assert s["min_person_distance_m"] == pytest.approx(0.35)
    # t = 0.1: person 2 (0.25 m) appears: below 0.31 but not 0.21
    m.update(0.1, np.zeros(2), 0.0, people, np.array([True, True, True]), _place(people))
    s = m.summary()
    assert s["collision_031"] and not s["collision_021"] and s["first_collision_031_s"] == 0.1


@pytest.mark.parametrize(
    "xy,touching",
    [
        (
            (0.0, 0.39),
            False,
        ),  # beside the chassis: 0.39 - 0.178 - 0.2 = 0.012 m clear, though inside the 0.427 m footprint circle
        # the chassis top rim (0.178 m, z 0.12) meets the capsule's rounded bottom (its axis ends at
        # z 0.2): they touch below a centre distance of 0.178 + sqrt(0.2^2 - 0.08^2) = 0.3613 m
        ((0.0, 0.37), False),
        ((0.0, 0.35), True),
        ((0.41, 0.0), True),  # in front: the arm box reaches 0.2173 m, 0.2173 + 0.2 = 0.4173 > 0.41
        ((0.42, 0.0), False),  # 0.0027 m clear of the arm box
        ((-0.39, 0.0), False),  # behind: only the chassis
    ],
)
def test_person_contact_follows_the_robots_shape(xy, touching) -> None:
    m = _metrics()
    people = np.array([xy])
    m.update(0.0, np.zeros(2), 0.0, people, np.array([True]), _place(people))
    assert m.summary()["person_contact"] is touching
    hidden = _metrics()  # off stage: never a contact
    hidden.update(0.0, np.zeros(2), 0.0, people, np.array([False]), _place(people))
    assert not hidden.summary()["person_contact"]


def test_goal_path_length_and_success() -> None:
    m = _metrics()
    for k, x in enumerate([0.0, 1.0, 2.5, 4.0, 4.8]):  # path 4.8 m; 4.8 is within 0.3 of 5.0
        done = m.update(0.1 * k, np.array([x, 0.0]), 0.0, np.zeros((0, 2)), np.zeros(0, bool), _DATA)
    assert done == "goal"
    s = m.summary()
    assert s["success"] and s["success_paper"] and s["reached_goal"]
    assert s["path_length_m"] == pytest.approx(4.8)
    assert s["time_to_goal_s"] == pytest.approx(0.4)
    assert s["min_person_distance_m"] is None


def test_timeout_and_tip_over() -> None:
    m = _metrics()
    assert m.update(10.0, np.zeros(2), 0.0, np.zeros((0, 2)), np.zeros(0, bool), _DATA) == "timeout"
    m = _metrics()
    assert m.update(1.0, np.zeros(2), math.radians(60), np.zeros((0, 2)), np.zeros(0, bool), _DATA) == "tipped_over"
    assert not m.summary()["success"] and "tipped over" in m.summary()["error"]["message"]
