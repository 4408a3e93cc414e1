"""The paper's reward terms as Nav2-style critics: one read-only context in, a (K,) cost out.

The paper maximises a return, the sum over the horizon of f_phi = sum_i lambda_i phi_i. Here every
term is written as a cost (cost = -reward, lower is better, as Nav2 and pytorch_mppi do), so that
each critic is `weight * raw ** power` with raw >= 0 where the power is not 1, and the planner's
return is minus the total cost. Every critic has `weight`, `power` and `enabled`; scenario files set
them under `critics: {name: {...}}`.

| name | paper | raw cost of one plan (K,) |
|---|---|---|
| map | phi1, reward map f_c | sum over steps of the local costmap at the robot position |
| collision | phi2, CoLoss | sum over steps and people of 1 - sig(beta (d - gamma_coll)), d: closest approach |
| imitation | phi3 | - log-likelihood of the plan under the human policy (learned predictors) |
| social | phi4, social influence | sum over people: final predicted position with the robot - without it |
| goal | (not in the paper: its goal enters through phi3) | sum over steps of the distance to the local goal |

The map term is evaluated at S points per step (`substeps`, along the robot's chord) and averaged
over them, so its scale does not depend on S. The collision term uses, per step and person, the
closest approach of the robot's chord and the person's straight segment between the predicted
step ends (`continuous: true`, exact for that linear motion) or the step end alone as in the paper
(`continuous: false`). The paper evaluates at the step ends, where its benchmark also measured;
the twin measures every 0.1 s, and a person crossing at 1.6 m/s relative speed moves 0.64 m in a
0.4 s step, so a close pass can lie between two step ends.

The imitation and social critics need a predictor that provides likelihoods or unconditioned
forecasts; with one that does not (constant velocity) they are left out, which `build_critics`
decides once, at construction.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from planner.costmap import LocalCostmap
from planner.predict import Prediction, Predictor
from planner.settings import CollisionParams, CriticParams, critic_params


@dataclass(frozen=True)
class CriticContext:
    """Everything a critic may read about one batch of K plans (read-only by convention)."""

    actions: torch.Tensor  # (K, T, 2) feasible (v_mps, w_radps) per step
    start: torch.Tensor  # (3,) world x_m, y_m, yaw_rad now
    states: torch.Tensor  # (K, T, 3) world x_m, y_m, yaw_rad after steps 1..T
    people_now: torch.Tensor  # (H, 2) people positions now
    people: torch.Tensor  # (K or 1, T, H, 2) predicted people after steps 1..T (1: shared by all plans)
    goal: torch.Tensor  # (2,) the local goal, world
    costmap: LocalCostmap
    prediction: Prediction
    substeps: int  # S: phi1 reads the map at the end of each of the S substeps of each step


class Critic:
    """Base class: subclasses implement `raw(ctx) -> (K,)`; `__call__` applies weight and power."""

    name = "critic"

    def __init__(self, params: CriticParams) -> None:
        self.params = params
        self.weight = float(params.weight)
        self.power = float(params.power)
        self._plain = self.power == 1.0  # resolved once: no pow in the common case

    def raw(self, ctx: CriticContext) -> torch.Tensor:  # pragma: no cover - abstract
        raise NotImplementedError

    def __call__(self, ctx: CriticContext) -> torch.Tensor:
        raw = self.raw(ctx)
        if self._plain:
            return raw * self.weight
        return raw.clamp_min(0.0).pow(self.power) * self.weight


class MapCritic(Critic):
    """phi1: the local costmap along the plan, averaged over the substeps of each step."""

    name = "map"

    def __init__(self, params: CriticParams) -> None:
        super().__init__(params)
        self._fractions = np.zeros(0, dtype=np.float32)

    def raw(self, ctx: CriticContext) -> torch.Tensor:
        s = ctx.substeps
        if len(self._fractions) != s:  # the chord's points: 1/S, 2/S, .., 1 of the way along
            self._fractions = np.arange(1, s + 1, dtype=np.float32) / np.float32(s)
        return ctx.costmap.along(ctx.start, ctx.states, self._fractions).sum(dim=1) * (1.0 / s)


class CollisionCritic(Critic):
    """phi2: sum over steps and people of 1 - sig(beta (d - gamma)) = sig(beta (gamma - d)).

    E.g. beta 35, gamma 0.2: 0.5 at d = 0.2 m, 0.029 at 0.3 m, 0.00091 at 0.4 m. With `continuous`,
    d is the minimum over tau in [0, 1] of |(r0 - p0) + tau ((r1 - r0) - (p1 - p0))|: robot r and
    person p both moving linearly from the step's start (0) to its end (1); without, d at the step's
    end. Computed by `planner.collision_kernel` (compiled; tests hold it to this definition written
    in eager PyTorch).
    """

    name = "collision"

    def __init__(self, params: CollisionParams) -> None:
        super().__init__(params)
        self.beta = float(params.beta_per_m)
        self.gamma = float(params.gamma_m)
        self.continuous = bool(params.continuous)
        # imported here, not with this module: planners that only share planner.sampling (GCBC, the RL
        # policies, DWA over predictions) never score collisions and need not load numba
        from planner.collision_kernel import collision_cost

        self._cost = collision_cost

    def raw(self, ctx: CriticContext) -> torch.Tensor:
        k = ctx.states.shape[0]
        if ctx.people.shape[2] == 0:
            return torch.zeros(k, dtype=ctx.states.dtype)
        return self._cost(ctx.states, ctx.start, ctx.people, ctx.people_now, self.beta, self.gamma, self.continuous)


class GoalCritic(Critic):
    """Goal progress: sum over steps of the distance from the robot to the local goal.

    Adding a constant to every plan's cost does not change MPPI's weights, so this is the same as
    rewarding the distance gained at each step.
    """

    name = "goal"

    def raw(self, ctx: CriticContext) -> torch.Tensor:
        dx = ctx.states[..., 0] - ctx.goal[0]
        dy = ctx.states[..., 1] - ctx.goal[1]
        return torch.hypot(dx, dy).sum(dim=1)


class ImitationCritic(Critic):
    """phi3: minus the plan's log-likelihood under the human policy (summed over the horizon)."""

    name = "imitation"

    def raw(self, ctx: CriticContext) -> torch.Tensor:
        assert ctx.prediction.log_likelihood is not None  # guaranteed by build_critics
        return -ctx.prediction.log_likelihood


class SocialCritic(Critic):
    """phi4: sum over people of |S_bar_T - S_T|, final positions without and with the robot's plan."""

    name = "social"

    def raw(self, ctx: CriticContext) -> torch.Tensor:
        p = ctx.prediction
        assert p.xy_unconditioned is not None  # guaranteed by build_critics
        diff = p.xy[:, -1] - p.xy_unconditioned[-1]  # (K, H, 2)
        return torch.linalg.vector_norm(diff, dim=-1).sum(dim=-1)


# name -> critic class (their parameters and the capabilities they need: settings.CRITIC_PARAMS)
CRITICS: dict[str, type[Critic]] = {
    "map": MapCritic,
    "collision": CollisionCritic,
    "imitation": ImitationCritic,
    "social": SocialCritic,
    "goal": GoalCritic,
}


def build_critics(config: Mapping[str, Any], predictor: Predictor, where: str) -> list[Critic]:
    """The enabled critics, in `settings.CRITIC_PARAMS` order, from `critics:` parameters (name ->
    dict); `settings.critic_params` decides which, from the predictor's capabilities."""
    capabilities = {
        name: bool(getattr(predictor, name, False)) for name in ("provides_log_likelihood", "provides_unconditioned")
    }
    return [CRITICS[name](params) for name, params in critic_params(config, capabilities, where)]
