"""The RL baselines' policy network (the actor of TD3, TD3+BC and CQL), as the shipped weights hold it.

An MLP over `planner.rlstate.flat`'s vector: Linear + ReLU per hidden layer, then Linear + tanh, giving the
normalised action (v / v_max, w / w_max) in [-1, 1]^2, as `twin.gym`'s action space. The libraries the
trainers use build this same network (stable-baselines3's TD3 actor; d3rlpy's deterministic policy, and
for CQL the mean of its squashed Gaussian, which is its deterministic action), and `twin.rl.export`
copies their weights into it, checked against the library's own prediction. So a shipped policy runs with
torch alone; the `rl` extra only trains.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from planner.models.common import Saved
from planner.rlstate import flat_size
from planner.settings import POLICY_ALGORITHMS as ALGORITHMS


@dataclass(frozen=True)
class PolicyConfig:
    """What a policy was trained on: the state's shape (`planner.rlstate`) and its history spacing, the
    network, how long each action is held (the environment's step, `twin.gym`'s steps_per_action x the
    control period) and the robot limits its normalised actions were scaled by."""

    algorithm: str
    hidden: tuple[int, ...] = (256, 256)
    people: int = 5
    people_radius_m: float = 5.0
    history_steps: int = 8
    action_period_s: float = 0.4
    history_dt_s: float = 0.4
    v_max_mps: float = 0.7
    w_max_radps: float = 1.0

    def __post_init__(self) -> None:
        if self.algorithm not in ALGORITHMS:
            raise ValueError(f"algorithm {self.algorithm!r}: one of {', '.join(ALGORITHMS)}")
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden must be one or more positive widths, got {self.hidden}")
        positive = (self.people_radius_m, self.action_period_s, self.history_dt_s, self.v_max_mps, self.w_max_radps)
        if self.people < 1 or self.history_steps < 1 or not all(x > 0 for x in positive):
            raise ValueError(f"a policy needs people, history_steps >= 1 and positive lengths and limits: {self}")

    @property
    def inputs(self) -> int:
        return flat_size(self.people, self.history_steps)


class PolicyNet(nn.Module, Saved):
    """state vector (..., inputs) -> normalised action (..., 2) in [-1, 1]."""

    KIND = "policy"
    VERSION = 1
    CONFIG = PolicyConfig

    def __init__(self, config: PolicyConfig) -> None:
        super().__init__()
        self.config = config
        widths = (config.inputs, *config.hidden)
        layers: list[nn.Module] = []
        for a, b in zip(widths[:-1], widths[1:]):
            layers += [nn.Linear(a, b), nn.ReLU()]
        layers.append(nn.Linear(widths[-1], 2))
        self.layers = nn.Sequential(*layers)
        self.meta: dict = {}

    def linears(self) -> list[nn.Linear]:
        """The linear layers in order (what the exporters fill)."""
        return [m for m in self.layers if isinstance(m, nn.Linear)]

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.tanh(self.layers(x))
