"""A trained RL policy as a planner (`policy`; the presets `td3`, `td3-bc`, `cql` name the shipped ones).

Every action period (the policy file's `action_period_s`, 0.4 s: `twin.gym`'s step, so a whole number of
control periods) the planner builds the agent's state (`planner.rlstate`, exactly what the environment
observed in training; another history length is trimmed or padded as the learned predictors do), runs the
network (`planner.models.policy`, torch alone, one thread) and holds the command (a0 v_max, a1 w_max, the
limits the policy was trained with) until the next one, as the environment holds an action for its step.
The robot's own limits and acceleration limits (the dynamic window) then apply in the twin, as they did
in training; a scenario with other limits clips the policy's commands to its own.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from planner import rlstate
from planner.api import Command, Observation, ParameterError, PlanInfo, PlannerContext
from planner.models.policy import PolicyNet
from planner.params import from_kwargs
from planner.registry import register
from planner.sampling import torch_threads
from planner.settings import PolicyParams


@register("policy")
class PolicyPlanner:
    """Executes a trained policy's action, held for its action period; fields of `PolicyParams`."""

    name = "policy"

    def __init__(self, context: PlannerContext, **params: Any) -> None:
        self.params: PolicyParams = from_kwargs(PolicyParams, params, self.name)
        try:
            self.net = PolicyNet.load(self.params.weights)
        except (OSError, ValueError) as e:
            raise ParameterError(f"{self.name}: weights: {e}", ("weights",)) from None
        c = self.net.config
        ratio = c.action_period_s / context.control_period_s
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ParameterError(
                f"{self.name}: the policy holds each action {c.action_period_s} s, not a whole number of the "
                f"scenario's control periods ({context.control_period_s} s)",
                ("weights",),
            )
        if context.history_dt_s is not None and abs(context.history_dt_s - c.history_dt_s) > 1e-9:
            raise ParameterError(
                f"{self.name}: the policy was trained on histories {c.history_dt_s} s apart, the scenario's "
                f"are {context.history_dt_s} s apart (people.history_dt_s)",
                ("weights",),
            )
        self.hold_steps = round(ratio)
        self.control_period_s = context.control_period_s
        self._scale = np.array([c.v_max_mps, c.w_max_radps])
        self.reset(0)

    def reset(self, seed: int) -> None:
        self._next_step: int | None = None  # the control step of the next decision
        self._command = Command(0.0, 0.0)
        self._action = np.zeros(2)

    def plan(self, obs: Observation) -> tuple[Command, PlanInfo]:
        c = self.net.config
        step = round(obs.t_s / self.control_period_s)
        if self._next_step is None or step >= self._next_step:
            x = rlstate.flat(rlstate.state(obs, c.people, c.people_radius_m, c.history_steps))
            with torch_threads(1), torch.no_grad():
                a = self.net(torch.from_numpy(x)).numpy().astype(float)
            self._action = np.clip(a, -1.0, 1.0)
            v, w = self._action * self._scale
            self._command = Command(float(v), float(w))
            self._next_step = step + self.hold_steps
        info = PlanInfo(diagnostics={"action_v": float(self._action[0]), "action_w": float(self._action[1])})
        return self._command, info
