"""CEM with the MPPI critics: toy worlds, determinism, elites, parameters."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from planner.api import ParameterError
from planner.predict import Prediction
from planner.registry import PREDICTORS, make
from planner.settings import CEMParams
from tests.planner.toyworld import CONTEXT, StandInPredictor, Walker, drive, make_obs, wall_grid


def test_defaults():
    p = CEMParams()
    assert (p.samples, p.iterations, p.elite_fraction, p.horizon_steps) == (800, 3, 0.1, 12)


def test_free_space_and_a_crossing_person():
    run = drive("cem", (5.0, 1.0), steps=150, stop_within=0.3, samples=300)
    assert np.hypot(*(run.poses[-1, :2] - (5.0, 1.0))) <= 0.3
    run = drive("cem", (6.0, 0.0), walkers=[Walker((3.0, -4.0), (0.0, 1.0))], steps=200, stop_within=0.3, samples=300)
    assert np.hypot(*(run.poses[-1, :2] - (6.0, 0.0))) <= 0.3
    assert run.min_person_distance() > 0.3


def test_static_wall_is_avoided():
    wall = [((2.0, -1.5), (2.0, 1.5))]
    run = drive("cem", (4.5, 0.0), segments=wall, static_map=wall_grid(wall), steps=250, stop_within=0.3, samples=300)
    assert np.hypot(*(run.poses[-1, :2] - (4.5, 0.0))) <= 0.3


def test_elites_and_determinism():
    obs = make_obs((0, 0, 0), (0.2, 0), (5, 0), walkers=[Walker((2.0, 0.2), (0.0, 0.0))], t_s=1.0)
    a, b = make("cem", CONTEXT, samples=100), make("cem", CONTEXT, samples=100)
    a.reset(5)
    b.reset(5)
    (ca, ia), (cb, ib) = a.plan(obs), b.plan(obs)
    assert ca == cb
    np.testing.assert_array_equal(ia.plan_world, ib.plan_world)
    assert ia.diagnostics["elites"] == 10.0
    parts = sum(v for k, v in ia.cost_terms.items() if k != "total")
    assert ia.cost_terms["total"] == pytest.approx(parts, rel=1e-6)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"elite_fraction": 0.0}, "elite_fraction"),
        ({"iterations": 0}, "iterations must be >= 1"),
        ({"min_noise_v_mps": -1.0}, "min_noise_v_mps"),
    ],
)
def test_bad_parameters(params, message):
    with pytest.raises(ParameterError, match=message):
        make("cem", CONTEXT, **params)


class LatentLine(StandInPredictor):
    """A stand-in for a NIAR's robot row: z (K, T, 2) decodes to steps of 0.15 + 0.05 tanh(z_0) m along +x."""

    name = "test-latent-line"

    def begin(self, scene) -> None:
        self.start = scene.robot_state[:2]
        self.people = scene.position

    def predict(self, scene, robot_plans):
        k = robot_plans.shape[0]
        return Prediction(xy=self.people.expand(k, self.horizon, -1, -1))

    def robot_paths(self, z: torch.Tensor) -> torch.Tensor:
        steps = torch.stack([0.15 + 0.05 * torch.tanh(z[..., 0]), torch.zeros_like(z[..., 0])], dim=-1)
        return self.start + steps.cumsum(1)


def test_latent_space_refits_the_noise_and_plans_the_elites_mean_feasible_actions():
    obs = make_obs((0, 0, 0), (0.3, 0), (5, 0), t_s=1.0)
    with PREDICTORS.registered("test-latent-line", LatentLine):
        planner = make("cem", CONTEXT, predictor="test-latent-line", space="latent", samples=60)
        calls = []
        evaluate = planner.core.evaluate
        planner.core.evaluate = lambda problem, requested: calls.append(evaluate(problem, requested)) or calls[-1]
        planner.reset(1)
        cmd, info = planner.plan(obs)
    assert len(calls) == 3  # one evaluation per iteration
    # straight ahead along the robot's heading: the tracked actions never turn, and the goal ahead
    # makes the elites the faster paths, so each refit draws faster requests than the last
    speeds = [ev.actions[..., 0].mean().item() for ev in calls]
    assert all(abs(ev.actions[..., 1]).max() < 1e-5 for ev in calls)
    assert speeds[0] < speeds[1] < speeds[2]
    last = calls[-1]
    elite = torch.topk(last.total, 6, largest=False).indices  # 10 % of 60
    plan = planner.core.dynamics.rollout(torch.zeros(3), last.actions[elite].mean(0, keepdim=True))[0]
    np.testing.assert_allclose(info.plan_world, plan.numpy(), atol=1e-6)
    assert info.cost_terms["total"] == pytest.approx(float(last.total[elite].mean()), rel=1e-5)
    assert cmd.w_radps == pytest.approx(0.0, abs=1e-6)
