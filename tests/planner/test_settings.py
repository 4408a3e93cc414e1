"""planner.settings: the built-in planners' parameters known without building a planner, and
`registry.check` refusing exactly what `registry.make` refuses."""

from __future__ import annotations

import pytest

from planner import registry, settings
from planner.api import ParameterError, PlannerContext, RobotLimits
from planner.models.data import STEP_S
from tests.helpers import require_learned_weights, uses_learned_models

CONTEXT = PlannerContext(RobotLimits(), 0.1, 0.4)


def test_the_tables_cover_every_registered_planner():
    assert set(settings.builtin_names()) == set(registry.names())
    assert set(settings.PREDICTORS) == set(registry.predictor_names())


@pytest.mark.parametrize("name", sorted(settings.PREDICTORS))
def test_a_predictor_spec_is_what_the_predictor_says_of_itself(name):
    require_learned_weights()
    spec, predictor = settings.PREDICTORS[name], registry.make_predictor(name, 0.4, 12)
    assert spec.history_dt_s == predictor.history_dt_s
    assert (spec.conditioned, spec.provides_log_likelihood, spec.provides_unconditioned) == (
        predictor.conditioned,
        predictor.provides_log_likelihood,
        predictor.provides_unconditioned,
    )
    assert spec.robot_policy == callable(getattr(predictor, "joint_mode", None))
    assert spec.robot_latent == callable(getattr(predictor, "robot_paths", None))
    assert settings.LEARNED_STEP_S == STEP_S


# `policy` runs a weights file it must be given; its presets (td3, td3-bc, cql) name the shipped ones
@pytest.mark.parametrize("name", [n for n in registry.names() if n != "policy"])
def test_check_accepts_every_planner_as_shipped(name):
    settings.check(name, {}, 0.4)
    registry.check(name, CONTEXT, {})


def test_the_policy_planner_needs_its_weights_named():
    with pytest.raises(ParameterError, match="weights: name a policy file") as e:
        settings.check("policy", {}, 0.4)
    assert e.value.key == ("weights",)
    settings.check("policy", {"weights": settings.POLICY_WEIGHTS["td3"]}, 0.4)


BAD = [
    ("mppi", {"samples": 10**8}, ("samples",)),
    ("mppi", {"sampels": 8}, ("sampels",)),
    ("mppi", {"costmap": {"resolution_m": 0.0}}, ("costmap", "resolution_m")),
    ("mppi", {"global_plan": {"lookahead_min_m": -1.0}}, ("global_plan", "lookahead_min_m")),
    ("mppi", {"critics": {"imitation": {"enabled": True}}}, ("critics", "imitation", "enabled")),
    ("mppi", {"predictor": "oracle"}, ("predictor",)),
    ("cem", {"elite_fraction": 2.0}, ("elite_fraction",)),
    ("dwa", {"heading_weight": 0.0, "clearance_weight": 0.0, "velocity_weight": 0.0}, ("heading_weight",)),
    ("dwa-pred", {"horizon_steps": 0}, ("horizon_steps",)),
    ("gcbc", {"predictor": "constant_velocity"}, ("predictor",)),
    ("constant", {"v_mps": "fast"}, ("v_mps",)),
    ("mppi-nar", {"predictor_params": {"goal_samples": 0}}, ("predictor_params", "goal_samples")),
    ("mppi-nar", {"predictor": "constant_velocity"}, ("critics", "imitation", "enabled")),
    ("gcbc-niar", {"predictor_params": {"colour": 1}}, ("predictor_params", "colour")),
    # options that would do nothing where they are given
    ("mppi-nar", {"predictor_params": {"people_see_robot": False}}, ("predictor_params", "people_see_robot")),
    ("gcbc-niar", {"predictor_params": {"stochastic": True}}, ("predictor_params",)),
]


@pytest.mark.parametrize(("name", "params", "key"), BAD)
def test_check_refuses_what_make_refuses_at_the_same_key(name, params, key):
    with pytest.raises(ParameterError) as checked:
        registry.check(name, CONTEXT, params)
    assert checked.value.key == key
    if uses_learned_models(name):
        require_learned_weights()
    with pytest.raises(ParameterError) as built:
        registry.make(name, CONTEXT, **params)
    assert built.value.key == key and str(built.value) == str(checked.value)


def test_check_refuses_a_history_spacing_as_make_does():
    require_learned_weights()
    context = PlannerContext(RobotLimits(), 0.1, 0.5)
    for call in (lambda: registry.check("mppi-niar", context, {}), lambda: registry.make("mppi-niar", context)):
        with pytest.raises(ParameterError, match="history 0.4 s apart") as e:
            call()
        assert e.value.key == ("predictor",)
    registry.check("mppi", context, {})  # constant velocity: any spacing


def test_an_unknown_planner_is_a_key_error_listing_the_names():
    with pytest.raises(KeyError, match="unknown planner 'mpi'.*mppi"):
        registry.check("mpi", CONTEXT, {})
