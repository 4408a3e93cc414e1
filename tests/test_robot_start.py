"""The robot's start: an initial velocity that the physics carries, and starts among intangible people."""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

import planner.api as papi
from tests.helpers import write_people, write_scenario
from twin import scenario
from twin.episode import Episode


def _scenario(
    tmp_path: Path, v: float, w: float, command: tuple[float, float], yaw: float = 0.7, timeout_s: float = 0.1
) -> Path:
    return write_scenario(
        tmp_path,
        f"""
        version: 1
        name: moving_start
        timeout_s: {timeout_s}
        robot:
          start: {{x: 1.0, y: -2.0, yaw_rad: {yaw}, v_mps: {v}, w_radps: {w}}}
        goal: {{x: 9.0, y: 9.0}}
        planner: {{name: constant, params: {{v_mps: {command[0]}, w_radps: {command[1]}}}}}
    """,
    )


class _Speeds:
    """Step observer: the base's measured (v, w) at every control step."""

    def __init__(self, episode: Episode) -> None:
        self.episode, self.seen = episode, []

    def __call__(self, view) -> None:
        self.seen.append(self.episode.robot.velocity().copy())


@pytest.mark.parametrize("v, w", [(0.5, 0.0), (0.6, 0.8), (0.3, -0.5)])
def test_the_robot_starts_moving_at_its_start_velocity(tmp_path: Path, v: float, w: float) -> None:
    sc, p = scenario.load(_scenario(tmp_path, v, w, (v, w)))
    ep = Episode.build(sc, p, None)
    speeds = _Speeds(ep)
    ep.run(step_observers=(speeds,))
    at_start, after_one_step = speeds.seen
    # at t = 0 the base moves at exactly the start velocity (qvel set at reset)
    assert at_start == pytest.approx([v, w], abs=1e-9)
    # and one control step (0.1 s of physics) later with the same command it still does: the wheels turn
    # to match, so neither friction nor the wheel servos brake it. From rest the rate limits would allow
    # only 0.5 m/s^2 x 0.1 s = 0.05 m/s and 3.2 rad/s^2 x 0.1 s = 0.32 rad/s.
    assert after_one_step[0] == pytest.approx(v, abs=0.01)
    assert after_one_step[1] == pytest.approx(w, abs=0.02)


def test_the_wheels_turn_with_the_base_from_the_first_substep(tmp_path: Path) -> None:
    # wheels at rest under a moving base would drag it down (to about 0.50 m/s within 10 ms here) until
    # the servos caught up; rolling from the start, the speed holds through every substep
    sc, p = scenario.load(_scenario(tmp_path, 0.6, 0.8, (0.6, 0.8)))
    ep = Episode.build(sc, p, None)
    model, data = ep.world.model, ep.world.data
    ep.robot.reset(0.6, 0.8)
    mujoco.mj_forward(model, data)
    ep.robot.apply(papi.Command(0.6, 0.8))
    speeds = []
    for _ in range(sc.physics.substeps):
        mujoco.mj_step(model, data)
        speeds.append(ep.robot.velocity())
    speeds = np.array(speeds)
    assert np.abs(speeds[:, 0] - 0.6).max() < 0.005
    assert np.abs(speeds[:, 1] - 0.8).max() < 0.01


def test_the_commanded_velocity_continues_from_the_start_velocity(tmp_path: Path) -> None:
    # commanded to stop, the rate limiter brakes from the start speed: 0.6 - 0.5 m/s^2 x 0.1 s at step 0
    sc, p = scenario.load(_scenario(tmp_path, 0.6, 0.0, (0.0, 0.0)))
    ep = Episode.build(sc, p, None)
    applied = []
    ep.run(step_observers=(lambda view: applied.append(view.command.v_mps),))
    assert applied[0] == pytest.approx(0.55)


def test_the_start_moves_the_robot_along_its_heading(tmp_path: Path) -> None:
    yaw = 0.7
    sc, p = scenario.load(_scenario(tmp_path, 0.5, 0.0, (0.5, 0.0), yaw=yaw, timeout_s=1.0))
    ep = Episode.build(sc, p, None)
    ep.run()
    x, y, heading = ep.robot.pose()
    # 1 s at 0.5 m/s along yaw 0.7 from (1, -2)
    assert x == pytest.approx(1.0 + 0.5 * math.cos(yaw), abs=0.02)
    assert y == pytest.approx(-2.0 + 0.5 * math.sin(yaw), abs=0.02)
    assert heading == pytest.approx(yaw, abs=0.01)


def test_a_start_velocity_outside_the_limits_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(scenario.ScenarioError) as e:
        scenario.load(_scenario(tmp_path, 0.9, 1.5, (0.0, 0.0)))
    text = str(e.value)
    assert "robot.start.v_mps: 0.9 m/s is outside robot.limits [0, 0.7]" in text
    assert "robot.start.w_radps: 1.5 rad/s is outside robot.limits [-1, 1]" in text
    assert "t.yaml:6:49: robot.start.v_mps" in text  # the line and column of the field in the file


def test_a_start_at_rest_hashes_as_before_the_start_had_a_speed(tmp_path: Path) -> None:
    sc, _ = scenario.load(_scenario(tmp_path, 0.0, 0.0, (0.0, 0.0)))
    doc = json.loads(sc.canonical_json())  # what a log holds: every field
    assert doc["robot"]["start"]["v_mps"] == 0.0 and doc["robot"]["start"]["w_radps"] == 0.0
    # the identity leaves out what every scenario meant before the fields existed
    del doc["robot"]["start"]["v_mps"], doc["robot"]["start"]["w_radps"], doc["scene"], doc["visuals"]
    assert sc.sha256() == hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    moving, _ = scenario.load(_scenario(tmp_path, 0.1, 0.0, (0.0, 0.0)))
    assert moving.sha256() != sc.sha256()


def _overlap(tmp_path: Path, tangible: bool) -> dict:
    # a person standing 0.1 m in front of the robot's centre, inside its footprint
    write_people(tmp_path, [(10 * k, 4, 0.1, 0.0) for k in range(10)])
    path = write_scenario(
        tmp_path,
        f"""
        version: 1
        name: overlap
        timeout_s: 1
        goal: {{x: 4.0, y: 0.0}}
        planner: {{name: constant}}
        people: {{file: people.txt, tangible: {str(tangible).lower()}}}
    """,
    )
    sc, p = scenario.load(path)
    return Episode.build(sc, p, None).run().metrics


def test_a_start_inside_an_intangible_person_runs_and_counts_as_a_collision(tmp_path: Path) -> None:
    m = _overlap(tmp_path, tangible=False)
    assert m["error"] is None and m["termination"] == "timeout"
    assert m["collision_021"] and m["first_collision_021_s"] == 0.0
    assert m["person_contact"] and m["first_person_contact_s"] == 0.0
    assert m["min_person_distance_m"] == pytest.approx(0.1, abs=1e-6)


def test_a_start_inside_a_tangible_person_is_refused(tmp_path: Path) -> None:
    m = _overlap(tmp_path, tangible=True)
    assert m["termination"] == "physics_error" and m["error"]["kind"] == "person_inside_robot"
    assert np.isfinite(m["sim_time_s"])
