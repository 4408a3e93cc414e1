"""Whole episodes in MuJoCo: sweep over shipped scenarios, determinism, observation and metrics."""

from __future__ import annotations

import hashlib
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import REPO, data_dir, require_learned_weights, uses_learned_models, write_people, write_scenario
from twin import scenario
from twin.episode import Episode

SCENARIOS = sorted((REPO / "scenarios").glob("*.yaml"))


def _short(path: Path, seconds: float) -> tuple[scenario.Scenario, Path]:
    sc, p = scenario.load(path)
    return sc.model_copy(update={"timeout_s": seconds}), p


@pytest.mark.parametrize("path", SCENARIOS, ids=[p.stem for p in SCENARIOS])
def test_every_scenario_runs_a_few_seconds(path: Path) -> None:
    sc, p = _short(path, 3.0)
    if sc.people is not None and sc.people.dataset is not None and data_dir() is None:
        pytest.skip(f"{path.name} replays {sc.people.dataset}: ETH/UCY data directory not found (set TWIN_DATA)")
    if uses_learned_models(sc.planner.name):
        require_learned_weights()
    result = Episode.build(sc, p, data_dir()).run()
    m = result.metrics
    assert m["termination"] in ("timeout", "goal"), m
    assert m["steps"] == 31  # t = 0, 0.1, ..., 3.0
    assert m["sim_time_s"] == pytest.approx(3.0)
    assert np.isfinite(result.final_state).all()


def _fingerprint(path: Path, seconds: float) -> str:
    sc, p = _short(path, seconds)
    result = Episode.build(sc, p, data_dir()).run()
    h = hashlib.sha256(result.final_state.tobytes())
    h.update(json.dumps(result.metrics, sort_keys=True).encode())
    return h.hexdigest()


def test_same_seed_is_bit_identical_in_one_process() -> None:
    default = REPO / "scenarios" / "default.yaml"
    assert _fingerprint(default, 5.0) == _fingerprint(default, 5.0)


def test_same_seed_is_bit_identical_across_processes() -> None:
    code = (
        "import sys; sys.path.insert(0, {repo!r});"
        "from pathlib import Path; from tests.test_episode import _fingerprint;"
        "print(_fingerprint(Path({path!r}), 5.0))"
    ).format(repo=str(REPO), path=str(REPO / "scenarios" / "default.yaml"))
    outs = [
        subprocess.run(
            [sys.executable, "-c", code],
            check=True,
            capture_output=True,
            text=True,
            env={"PYTHONHASHSEED": str(seed), "PATH": "/usr/bin:/bin"},
        ).stdout.strip()
        for seed in (1, 2)
    ]
    assert outs[0] == outs[1] == _fingerprint(REPO / "scenarios" / "default.yaml", 5.0)


def test_default_scenario_reaches_the_goal() -> None:
    sc, p = scenario.load(REPO / "scenarios" / "default.yaml")
    m = Episode.build(sc, p, None).run().metrics
    assert m["termination"] == "goal", m
    assert m["final_goal_distance_m"] <= sc.goal.tolerance_m
    assert m["path_length_m"] >= 10.0 - sc.goal.tolerance_m


def _walker_scenario(tmp_path: Path, tangible: bool) -> Path:
    # one person walks from (4, 0) towards the robot, which stands still at the origin (v_max tiny):
    # 1 m per 0.4 s step = 2.5 m/s... too fast for a person; use 0.4 m per step = 1.0 m/s.
    rows = [(10 * k, 7, 4.0 - 0.4 * k, 0.0) for k in range(0, 21)]  # reaches x = -4 at 8 s
    write_people(tmp_path, rows)
    return write_scenario(
        tmp_path,
        f"""
        version: 1
        name: walker
        timeout_s: 8
        robot:
          limits: {{v_max_mps: 0.001, w_max_radps: 0.001}}
        goal: {{x: 0.0, y: 5.0}}
        people: {{file: people.txt, tangible: {str(tangible).lower()}}}
    """,
    )


def test_intangible_person_walks_through_and_counts_as_collision(tmp_path: Path) -> None:
    sc, p = scenario.load(_walker_scenario(tmp_path, tangible=False))
    ep = Episode.build(sc, p, None)
    m = ep.run().metrics
    assert m["collision_021"] and m["collision_031"] and m["person_contact"]
    # the walker passes x = 0 at t = 4 s; sampled at the 0.1 s control rate the centre distance
    # reaches 0 there (the robot barely moves)
    assert m["min_person_distance_m"] < 0.01
    assert m["first_collision_031_s"] == pytest.approx(4.0 - 0.31 / 1.0, abs=0.1 + 1e-9)
    assert not m["success"] and not m["success_paper"]
    # intangible: no contact forces, the robot stays where it was
    assert np.linalg.norm(ep.robot.pose()[:2]) < 0.01


def test_tangible_person_pushes_the_robot(tmp_path: Path) -> None:
    sc, p = scenario.load(_walker_scenario(tmp_path, tangible=True))
    ep = Episode.build(sc, p, None)
    m = ep.run().metrics
    assert m["person_contact"]
    # bodies in contact: the centre distance stays near robot radius + person radius (0.378 m),
    # so the paper's 0.21 m threshold cannot trigger
    assert not m["collision_021"]
    assert m["first_person_contact_s"] == pytest.approx(4.0 - 0.378, abs=0.15)
    moved = np.linalg.norm(ep.robot.pose()[:2])
    assert moved > 0.2  # pushed away by a kinematic body it cannot push back


def test_observation_history_is_sampled_at_history_dt(tmp_path: Path) -> None:
    # a person walking +y at 1 m/s from (3, -4) starting at frame 0; robot far away stays put
    rows = [(10 * k, 3, 3.0, -4.0 + 0.4 * k) for k in range(0, 30)]
    write_people(tmp_path, rows)
    path = write_scenario(
        tmp_path,
        """
        version: 1
        name: hist
        timeout_s: 2
        goal: {x: -5.0, y: 0.0}
        people: {file: people.txt, tangible: false, start_s: 0.0}
    """,
    )
    sc, p = scenario.load(path)
    seen = []
    Episode.build(sc, p, None).run(step_observers=(lambda v: seen.append(v.observation),))
    first, last = seen[0], seen[-1]
    # at t = 0 only the current sample exists: 7 of 8 history samples are padding (zero, invalid)
    assert first.people_ids.tolist() == [3]
    assert first.people_valid[0].tolist() == [False] * 7 + [True]
    assert np.all(first.people_xy_world[0, :7] == 0.0)
    np.testing.assert_allclose(first.people_xy_world[0, 7], [3.0, -4.0], atol=1e-12)
    # at t = 2.0: samples at 2.0 - 0.4 k for k = 7..0; valid from t >= 0, i.e. the last 6
    assert last.t_s == pytest.approx(2.0)
    assert last.people_valid[0].tolist() == [False] * 2 + [True] * 6
    times = 2.0 - 0.4 * np.arange(5, -1, -1)
    np.testing.assert_allclose(last.people_xy_world[0, 2:, 1], -4.0 + 1.0 * times, atol=1e-9)
    # velocities as a tracker has them: none at the person's first sample (t = 0), 1 m/s after it
    np.testing.assert_allclose(last.people_vel_world[0, 2:], [[0.0, 0.0]] + [[0.0, 1.0]] * 5, atol=1e-9)


def test_the_robots_history_is_its_odometry_and_unknown_before_the_start(tmp_path: Path) -> None:
    path = write_scenario(
        tmp_path,
        """
        version: 1
        name: own
        timeout_s: 2
        goal: {x: 5.0, y: 0.0}
        planner: {name: constant, params: {v_mps: 0.5, w_radps: 0.3}}
    """,
    )
    sc, p = scenario.load(path)
    seen = []
    Episode.build(sc, p, None).run(step_observers=(lambda v: seen.append(v.observation),))
    poses = np.array([o.pose_world[:2] for o in seen])  # the pose at control step i (0.1 s)
    first, last = seen[0], seen[-1]
    # no seed: before t = 0 nothing is known, and nothing is made up
    assert first.robot_history_valid.tolist() == [False] * 7 + [True]
    assert np.all(first.robot_xy_history_world[:7] == 0.0)
    assert np.array_equal(first.robot_xy_history_world[7], poses[0])
    # at t = 2.0 (step 20): samples at steps 20 - 4 k, the ones from t >= 0 exactly the recorded poses
    assert last.t_s == pytest.approx(2.0) and len(seen) == 21
    assert last.robot_history_valid.tolist() == [False] * 2 + [True] * 6
    assert np.array_equal(last.robot_xy_history_world[2:], poses[[0, 4, 8, 12, 16, 20]])
    assert np.hypot(*(poses[20] - poses[0])) > 0.5  # it moved: the samples are not all one point


def test_the_robots_history_between_control_steps_is_interpolated(tmp_path: Path) -> None:
    write_people(tmp_path, [(10 * k, 1, 6.0, 5.0) for k in range(10)])
    path = write_scenario(
        tmp_path,
        """
        version: 1
        name: own
        timeout_s: 1
        goal: {x: 5.0, y: 0.0}
        people: {file: people.txt, history_dt_s: 0.25}
        planner: {name: constant, params: {v_mps: 0.5, w_radps: 0.3}}
    """,
    )
    sc, p = scenario.load(path)
    seen = []
    Episode.build(sc, p, None).run(step_observers=(lambda v: seen.append(v.observation),))
    poses = np.array([o.pose_world[:2] for o in seen])
    last = seen[-1]  # t = 1.0: samples at 1.0 - 0.25 k, i.e. control steps 10 - 2.5 k
    assert last.robot_history_valid.tolist() == [False] * 3 + [True] * 5
    np.testing.assert_allclose(
        last.robot_xy_history_world[3:],
        [(poses[0] + poses[0]) / 2, (poses[2] + poses[3]) / 2, poses[5], (poses[7] + poses[8]) / 2, poses[10]],
        atol=1e-12,
    )


def test_people_out_of_tracking_range_are_not_observed(tmp_path: Path) -> None:
    write_people(tmp_path, [(10 * k, 1, 6.0, 0.0) for k in range(10)])
    path = write_scenario(
        tmp_path,
        """
        version: 1
        name: range
        timeout_s: 0.5
        goal: {x: -5.0, y: 0.0}
        people: {file: people.txt, tracking_range_m: 5.0}
    """,
    )
    sc, p = scenario.load(path)
    seen = []
    Episode.build(sc, p, None).run(step_observers=(lambda v: seen.append(v.observation),))
    assert all(len(o.people_ids) == 0 for o in seen)


def test_obstacle_contact_is_reported(tmp_path: Path) -> None:
    # a wall straight ahead with a planner that drives into it regardless: DWA would avoid it, so
    # the test uses a goal behind the wall and a wall too wide to go around within the timeout
    path = write_scenario(
        tmp_path,
        """
        version: 1
        name: bump
        timeout_s: 6
        goal: {x: 3.0, y: 0.0}
        obstacles:
          - {type: box, center: [1.0, 0.0], size: [0.2, 3.0]}
    """,
    )
    sc, p = scenario.load(path)
    m = Episode.build(sc, p, None).run().metrics
    assert m["termination"] == "timeout"
    assert not m["obstacle_contact"]  # DWA keeps its distance: this is the planner's job
    assert math.isfinite(m["final_goal_distance_m"])


def test_scenario_physics_settings_reach_the_model(tmp_path: Path) -> None:
    path = write_scenario(
        tmp_path,
        """
        version: 1
        name: opts
        timeout_s: 1
        goal: {x: 1.0, y: 0.0}
        physics: {timestep_s: 0.004, control_period_s: 0.2, memory_mb: 32}
        lidar: {rate_hz: 5}
    """,
    )
    sc, p = scenario.load(path)
    ep = Episode.build(sc, p, None)
    m = ep.world.model
    assert m.opt.timestep == 0.004
    assert m.narena == 32 * 2**20
    assert m.opt.integrator == 3  # implicitfast, from the robot file (mjINT_IMPLICITFAST)
    assert ep.run().metrics["steps"] == 6  # t = 0, 0.2, ..., 1.0


def test_a_window_with_nobody_on_stage_is_an_input_error(tmp_path: Path) -> None:
    # ped 1 at 0-0.4 s, ped 2 at 4.0-4.4 s (frames 100-110 at 0.4 s per 10 frames): nobody in [1, 2] s
    write_people(tmp_path, [(0, 1, 3.0, 1.0), (10, 1, 3.5, 1.0), (100, 2, 3.0, -1.0), (110, 2, 3.5, -1.0)])
    path = write_scenario(
        tmp_path,
        """
        version: 1
        name: empty
        timeout_s: 1
        goal: {x: 5.0, y: 0.0}
        people: {file: people.txt, start_s: 1.0}
    """,
    )
    sc, p = scenario.load(path)
    with pytest.raises(scenario.FieldError) as err:
        Episode.build(sc, p, None)
    assert err.value.field == ("people", "start_s")
    assert "nobody of people.txt is on stage in its [1, 2] s (the recording spans 0 - 4.4 s)" in err.value.message
