"""One home for the robot's limits and people's defaults: the scenario schema takes them from where they live."""

from __future__ import annotations

import dataclasses

import pytest
from pydantic import ValidationError

from planner.api import LOCOBOT_MAX_LIMITS, RobotLimits
from twin import scenario


def test_schema_limits_are_the_api_limits() -> None:
    names = [f.name for f in dataclasses.fields(RobotLimits)]
    assert list(scenario.Limits.model_fields) == names
    # the defaults: 0, 0.7 m/s, 1.0 rad/s, 0.5 m/s^2, 3.2 rad/s^2, the paper's LoCoBot limits
    assert scenario.Limits().robot_limits() == RobotLimits() == RobotLimits(0.0, 0.7, 1.0, 0.5, 3.2)


def test_one_conversion_keeps_every_field() -> None:
    lim = scenario.Limits(v_min_mps=-0.1, v_max_mps=0.5, w_max_radps=0.8, a_max_mps2=0.4, alpha_max_radps2=2.0)
    assert lim.robot_limits() == RobotLimits(-0.1, 0.5, 0.8, 0.4, 2.0)


def test_schema_bounds_are_the_locobot_maxima() -> None:
    widest = dataclasses.asdict(LOCOBOT_MAX_LIMITS)
    assert widest == {
        "v_min_mps": -0.7,
        "v_max_mps": 0.7,
        "w_max_radps": 3.14,
        "a_max_mps2": 10.0,
        "alpha_max_radps2": 50.0,
    }
    assert scenario.Limits(**widest).robot_limits() == LOCOBOT_MAX_LIMITS
    for name, value in widest.items():
        beyond = value * 1.01  # 1 % past the bound, away from zero: -0.707 for v_min, 0.707 m/s, ...
        with pytest.raises(ValidationError, match=name):
            scenario.Limits(**{name: beyond})


def test_people_defaults_have_one_home() -> None:
    people = scenario.People(file="p.txt")
    assert (people.radius_m, people.history_steps, people.history_dt_s) == (0.2, 8, 0.4)
    assert (scenario.PERSON_RADIUS_M, scenario.HISTORY_STEPS, scenario.HISTORY_DT_S) == (0.2, 8, 0.4)


def test_a_scene_with_nobody_uses_the_people_defaults(tmp_path) -> None:
    from twin.episode import Episode

    path = tmp_path / "alone.yaml"
    path.write_text("version: 1\nname: alone\ntimeout_s: 1.0\ngoal: {x: 1.0, y: 0.0}\n")
    sc, resolved = scenario.load(path)
    ep = Episode.build(sc, resolved, None)
    obs = ep.observations.observe(0.0, ep.lidar.scan())
    assert (obs.person_radius_m, obs.history_dt_s) == (scenario.PERSON_RADIUS_M, scenario.HISTORY_DT_S)
    assert ep.metrics.person_reach_m == scenario.PERSON_RADIUS_M
