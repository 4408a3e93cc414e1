"""Failure behaviour: impossible starts, NaN commands, full contact buffers are structured errors."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

import planner.api as papi
from tests.helpers import write_people, write_scenario
from twin import scenario
from twin.episode import Episode

BASE = """\
version: 1
name: fail
timeout_s: 3
goal: {x: 4.0, y: 0.0}
"""


def _run(tmp_path: Path, extra: str = "", planner: papi.Planner | None = None) -> dict:
    sc, p = scenario.load(write_scenario(tmp_path, BASE + extra))
    ep = Episode.build(sc, p, None)
    if planner is not None:
        ep.planner = planner
    return ep.run().metrics


class NaNAfter:
    """Drives forward, then returns NaN from the given step on (a broken planner)."""

    name = "nan-after"

    def __init__(self, step: int) -> None:
        self.step, self.calls = step, 0

    def reset(self, seed: int) -> None:
        self.calls = 0

    def plan(self, obs: papi.Observation) -> tuple[papi.Command, papi.PlanInfo]:
        self.calls += 1
        v = math.nan if self.calls > self.step else 0.3
        return papi.Command(v, 0.0), papi.PlanInfo()


def test_nan_command_is_an_error_not_a_reset(tmp_path: Path) -> None:
    m = _run(tmp_path, planner=NaNAfter(5))
    assert m["termination"] == "physics_error"
    err = m["error"]
    assert err["kind"] == "non_finite_command"
    assert err["step"] == 5 and err["t_s"] == pytest.approx(0.5)
    assert "nan" in err["message"] and "planner" in err["fix"]
    # the six states reached were counted (t = 0 to 0.5 s); the bad command at the sixth was not applied
    assert m["steps"] == 6


def test_person_inside_the_robot_at_start(tmp_path: Path) -> None:
    write_people(tmp_path, [(10 * k, 4, 0.1, 0.0) for k in range(10)])
    m = _run(tmp_path, "people: {file: people.txt}\n")
    assert m["termination"] == "physics_error"
    assert m["error"]["kind"] == "person_inside_robot"
    assert "[4]" in m["error"]["message"] and "exclude_ids" in m["error"]["fix"]


def test_person_close_beside_the_robot_at_start_is_not_inside(tmp_path: Path) -> None:
    # 0.39 m to the side: inside the 0.427 m footprint circle (arm box in front) but 0.03 m clear of
    # the chassis (touching needs < 0.361 m there, tests/test_metrics.py); a standing person
    write_people(tmp_path, [(10 * k, 4, 0.0, 0.39) for k in range(10)])
    m = _run(tmp_path, "people: {file: people.txt}\n")
    assert m["error"] is None and m["termination"] != "physics_error", m


def test_robot_inside_a_wall_at_start(tmp_path: Path) -> None:
    m = _run(tmp_path, "obstacles:\n  - {type: box, center: [0.0, 0.0], size: [0.2, 2.0]}\n")
    assert m["termination"] == "physics_error"
    assert m["error"]["kind"] == "robot_inside_obstacle"
    assert "robot.start" in m["error"]["fix"]


def test_timestep_far_too_large(tmp_path: Path) -> None:
    # 0.05 s steps: MuJoCo would silently soften the 0.02 s contacts to 0.1 s (2 x timestep)
    m = _run(tmp_path, "physics: {timestep_s: 0.05, control_period_s: 0.1}\n")
    assert m["termination"] == "physics_error"
    assert m["error"]["kind"] == "timestep_too_large"
    assert "physics.timestep_s <=" in m["error"]["fix"]


def test_crowd_too_large_for_memory_names_the_setting(tmp_path: Path) -> None:
    # 300 tangible people appear on top of the robot at 0.4 s (frame 10): hundreds of contacts, and
    # dense constraint matrices grow with their square, far beyond a 1 MB arena
    rows = [(0, 1000, 30.0, 30.0), (10, 1000, 30.0, 30.0)]
    rows += [(10, i, 0.05 * math.cos(i), 0.05 * math.sin(i)) for i in range(1, 301)]
    rows += [(20, i, 0.05 * math.cos(i), 0.05 * math.sin(i)) for i in range(1, 301)]
    write_people(tmp_path, sorted(rows))
    m = _run(tmp_path, "people: {file: people.txt, body: capsule}\nphysics: {memory_mb: 1}\n")
    assert m["termination"] == "physics_error"
    assert m["error"]["kind"] in ("mjWARN_CNSTRFULL", "mjWARN_CONTACTFULL")
    assert "physics.memory_mb" in m["error"]["fix"]
    assert m["error"]["t_s"] == pytest.approx(0.5)  # seen at the first control step after they appear
    # the same crowd with legs: the same warning (a person is one body with seven geoms)
    m = _run(tmp_path, "people: {file: people.txt}\nphysics: {memory_mb: 1}\n")
    assert m["termination"] == "physics_error" and m["error"]["kind"] in ("mjWARN_CNSTRFULL", "mjWARN_CONTACTFULL")


def test_crowd_whose_geoms_overflow_the_collision_pass_names_the_setting(tmp_path: Path) -> None:
    # 1000 intangible people with legs (7000 geoms) standing in a grid, away from the robot: the
    # collision pass's scratch space outgrows a 1 MB arena before any contact (MuJoCo's fatal error,
    # not a warning), at the first forward pass; the episode ends with the same error and fix
    rows = [(f, i, 5 + 0.4 * (i % 30), 0.4 * (i // 30)) for f in (0, 10) for i in range(1, 1001)]
    write_people(tmp_path, sorted(rows))
    m = _run(tmp_path, "people: {file: people.txt, tangible: false}\nphysics: {memory_mb: 1}\n")
    assert m["termination"] == "physics_error" and m["error"]["kind"] == "out_of_memory"
    assert m["error"]["t_s"] == 0.0 and "out of memory" in m["error"]["message"]
    assert "physics.memory_mb" in m["error"]["fix"]


def test_ordinary_episode_has_no_error(tmp_path: Path) -> None:
    m = _run(tmp_path)
    assert m["termination"] == "timeout" and m["error"] is None
    assert np.isfinite(m["path_length_m"])
