"""The learned planners inside the twin, with the shipped weights (planner/weights/nar.pt, niar.pt):
every learned preset runs, and MPPI-NAR and MPPI-NIAR reach the goal in the default scenario and
in UNIV (students003), as `mppi` does in tests/test_planners_in_twin.py.

One episode each, at the scenario's seed (0): not a statistic, since a single episode can turn on
float rounding in the NAR rollout. Success rates over seeds come from
`benchmarks/planners_in_twin.py` (and the model card, planner/weights/README.md).

Skipped, saying why, while the weights are not there. The MPPI-NAR episodes are the slow ones (the
NAR decoder runs 800 plans x 6 agents x 12 steps every 0.1 s control period; its cost:
benchmarks/learned_planners.py).
"""

from __future__ import annotations

from pathlib import Path

import pytest

from planner.builtin import PRESETS
from tests.helpers import REPO, require_data_dir, require_learned_weights
from twin import scenario
from twin.episode import Episode


def _load(name: str) -> tuple[scenario.Scenario, object]:
    return scenario.load(REPO / "scenarios" / name)


@pytest.mark.parametrize("planner", sorted(PRESETS))
def test_every_learned_planner_runs_in_the_twin(planner):
    require_learned_weights()
    sc, p = _load("default.yaml")
    params = {"samples": 200} if planner.startswith(("mppi", "cem")) else {}
    sc = sc.model_copy(update={"timeout_s": 1.0, "planner": scenario.PlannerSpec(name=planner, params=params)})
    m = Episode.build(sc, p, None).run().metrics
    assert m["termination"] == "timeout" and m["steps"] == 11


def _reaches_goal_in_default(name: str) -> None:
    require_learned_weights()
    sc, p = _load(f"default_{name.replace('-', '_')}.yaml")
    assert sc.planner.name == name
    m = Episode.build(sc, p, None).run().metrics
    assert m["termination"] == "goal", m
    assert m["final_goal_distance_m"] <= sc.goal.tolerance_m
    assert not m["obstacle_contact"]
    assert m["success"], m  # no person contact either


def _reaches_goal_in_univ(name: str) -> None:
    require_learned_weights()
    data = require_data_dir()
    sc, p = _load(f"univ_students003_{name.replace('-', '_')}.yaml")
    assert sc.planner.name == name
    m = Episode.build(sc, p, data).run().metrics
    assert m["termination"] == "goal", m
    assert m["final_goal_distance_m"] <= 0.3
    assert m["success_paper"], m  # no centre distance below 0.21 m


def test_mppi_niar_reaches_the_goal_in_the_default_scenario():
    _reaches_goal_in_default("mppi-niar")


def test_mppi_niar_reaches_the_goal_in_univ():
    _reaches_goal_in_univ("mppi-niar")


def test_mppi_nar_reaches_the_goal_in_the_default_scenario():
    _reaches_goal_in_default("mppi-nar")


def test_mppi_nar_reaches_the_goal_in_univ():
    _reaches_goal_in_univ("mppi-nar")


@pytest.mark.parametrize(
    "planner", ["mppi-nar-nsi", "mppi-nar-st", "cem-hybrid-st", "cem-hybrid-l", "mppi-tuned", "mppi-niar-tuned"]
)
def test_the_ablation_and_tuned_presets_reach_the_goal_in_the_default_scenario(planner):
    # the paper's Table 1 (b) ablations and the twin's tuned presets, as shipped, in the default scenario
    # with its people
    require_learned_weights()
    sc, p = _load("default.yaml")
    sc = sc.model_copy(update={"planner": scenario.PlannerSpec(name=planner)})
    m = Episode.build(sc, p, None).run().metrics
    assert m["termination"] == "goal", m
    assert m["final_goal_distance_m"] <= sc.goal.tolerance_m and not m["obstacle_contact"]


def test_the_tuned_niar_preset_runs_the_velocity_niar_from_any_directory(tmp_path, monkeypatch):
    # the preset names the shipped file by absolute path: a run from elsewhere loads the same weights
    from planner import registry, settings

    require_learned_weights()
    monkeypatch.chdir(tmp_path)
    base, params = settings.PRESETS["mppi-niar-tuned"]
    assert base == "mppi" and Path(params["predictor_params"]["weights"]).is_file()
    sc, p = _load("default.yaml")
    sc = sc.model_copy(update={"planner": scenario.PlannerSpec(name="mppi-niar-tuned")})
    ep = Episode.build(sc, p, None)
    niar = ep.planner.core.predictor.niar  # the velocity model: its encoder reads 7 channels
    assert niar.config.velocity_input and registry.names().count("mppi-niar-tuned") == 1
