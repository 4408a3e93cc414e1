"""The cross-entropy method with the same critics, registered as `cem` (the paper's CEM baseline).

One plan call: from the warm-started mean and the initial standard deviations, `iterations` times
(paper: 3): sample N_s sequences, clip and score them exactly as MPPI does (`SamplingCore`), keep
the best `elite_fraction`, and refit the Gaussian per step to the elites' feasible actions (mean and
standard deviation, the latter floored so that the search does not collapse). The command is the
final mean's first action, clipped into the window of one control period; the mean is rolled by
the elapsed time for the next call, as in `mppi` (see its module docstring).

With `space: latent` (the paper's CEM-Hybrid-L) the Gaussian is over the robot agent's latent noise
z (T, 2) of the predictor's NIAR instead, from N(0, I) at every call (z means nothing across calls:
the model's conditioning changes with the scene). Each draw is decoded into a path toward the
robot's goal (`robot_paths`), tracked into feasible controls (`TorchDynamics.track`) and scored as
above; the refit is to the elites' z. The plan is the mean of the final elites' feasible actions,
as in controls space.

PlanInfo.sample_weights are 1 / n_elite on the final elites and 0 elsewhere, so cost_terms (the
weighted sums) are the elites' mean costs.
"""

from __future__ import annotations

import math
from typing import Any

import torch

from planner.api import ParameterError, PlannerContext
from planner.registry import register
from planner.sampling import DTYPE, Evaluation, Problem, SamplingPlanner
from planner.settings import CEMParams, latent_needs_paths


@register("cem")
class CEMPlanner(SamplingPlanner):
    """CEM over (v, w) sequences or the robot's latent noise; parameters are the fields of `CEMParams`."""

    name = "cem"
    params_class = CEMParams

    def __init__(self, context: PlannerContext, **params: Any) -> None:
        super().__init__(context, **params)
        p = self.params
        self._elites = max(1, int(math.ceil(p.elite_fraction * p.samples)))
        if p.space == "latent":
            if not callable(getattr(self.predictor, "robot_paths", None)):
                raise ParameterError(latent_needs_paths(self.name, p.predictor), ("predictor",))
            self._floor = torch.tensor(p.min_noise_latent, dtype=DTYPE)
        else:
            self._floor = torch.tensor([p.min_noise_v_mps, p.min_noise_w_radps], dtype=DTYPE)

    def optimise(
        self, problem: Problem, mean: torch.Tensor
    ) -> tuple[torch.Tensor, Evaluation, torch.Tensor, dict[str, float]]:
        """`iterations` refits of the per-step Gaussian to the elites."""
        p, core = self.params, self.core
        latent = p.space == "latent"
        if latent:
            mean, std = torch.zeros_like(mean), torch.ones_like(mean)
        else:
            std = core.std.expand_as(mean)
        for _ in range(p.iterations):
            draw = mean + torch.randn(self._shape, generator=core.generator, dtype=DTYPE) * std
            if latent:
                paths = self.predictor.robot_paths(draw)  # type: ignore[attr-defined]
                requested = core.dynamics.track(problem.start, problem.velocity, paths)
            else:
                requested = draw
            ev = core.evaluate(problem, requested)
            elite = torch.topk(ev.total, self._elites, largest=False).indices
            chosen = draw[elite] if latent else ev.actions[elite]  # (E, T, 2)
            mean = chosen.mean(dim=0)
            std = torch.maximum(chosen.std(dim=0, correction=0), self._floor)
        # the plan: the last elites' mean feasible actions (in controls space the refitted mean itself),
        # a convex combination of feasible sequences and so feasible
        mean = ev.actions[elite].mean(dim=0)
        weights = torch.zeros(p.samples, dtype=DTYPE)
        weights[elite] = 1.0 / self._elites
        return mean, ev, weights, {"iterations": float(p.iterations), "elites": float(self._elites)}
