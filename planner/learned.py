"""The learned people predictors `nar`, `niar` and `hybrid`, behind `planner.predict`'s interface.

Every predictor treats the robot as one more agent (the paper: "humans perceive the robot as another
human"): agent 0 is the robot, agents 1..H the scene's people. The robot's observed history (8
samples, 0.4 s apart, the models' observation) is the observation's own robot history
(`Observation.robot_xy_history_world`: odometry, seeded at a takeover by the replaced person's past);
only its unobserved past (samples marked invalid, or no history given) is extrapolated backwards from
the current pose at the current velocity; a standing robot looks like a standing person.

Per planning step (`begin`, once): the models' encoders run on the joint scene, and the people's
goals come from ComputeHumanGoals (the paper's Algorithm "ComputeHumanGoals",
`planner.models.goals.compute_human_goals`): the goal-free NIAR draws `goal_samples` trajectories
per person with noise from `scene.generator`; the one with the best sum of log-density and reward
map is kept and its end point is that person's goal. The reward map is the scenario's static map
(a sample point inside an occupied cell costs `goal_map_penalty` nats), so predicted goals do not
lie behind walls. The robot's
goal is the planner's local goal (`scene.robot_goal`), moved out to `robot_goal_min_m` if nearer.

Per batch of K robot plans (`predict`):

- `nar`:
  - people xy (K, T, H, 2): NAR best response, the robot agent follows plan k and the people
    respond (most likely actions; with `stochastic`, actions sampled per plan, person and step);
  - log_likelihood (K,), phi3: the NAR density of plan k's steps;
  - xy_unconditioned, phi4: the NAR rollout of the people alone (no robot), one more column of the
    plans' rollout with the robot hidden where that is exact, else a rollout of its own (most
    likely, `stochastic` or not).
- `niar`:
  - people xy: the goal-conditioned NIAR, most likely (z = 0; with `stochastic` one draw of z per
    planning step), one forecast for all plans; with `people_see_robot: false` the people (and
    their goals) are encoded without the robot among their neighbours;
  - log_likelihood: the NIAR density of plan k (see below);
  - xy_unconditioned: none, the plan does not move the forecast.
- `hybrid`:
  - people xy: as niar;
  - log_likelihood: the NAR density of plan k with every person fixed to the NIAR forecast;
  - xy_unconditioned: none.

How a robot plan conditions NIAR. The paper's NIAR conditionals depend only on the latent noise,
the observation o and the goal ("each conditional is independent of other agents and time
steps"), so a plan cannot change the people's forecast: the robot enters their context only
through its observed (current) state, as one of the pooled neighbours (not even that with
`people_see_robot: false`), and the plan enters the
reward only through phi3, the density of the plan's steps as the robot agent's actions with the
robot's goal. NIAR is an inverse autoregressive flow: that density needs the noise that produces
the plan, z_t = L_t^-1 (a_t - mu_t(z_<t)), a triangular system. `likelihood_passes` Jacobi sweeps
solve it: 1 evaluates every step under the conditionals of the most likely path (z = 0; computed
once per planning step, so phi3 costs no network pass per plan), p sweeps are exact for the first
p steps, and `likelihood_passes = T` is the exact flow density (T decoder passes over K plans).

The NIAR-based predictors (`niar`, `hybrid`) also decode robot paths from latent draws
(`robot_paths(z)`: the robot agent's row of the goal-conditioned NIAR, toward the robot's goal, given
the people's observed pasts), the decision space of a CEM with `space: latent` (the paper's CEM-Hybrid-L).

The hybrid model (the paper's CEM-Hybrid: "a hybrid NIAR and NAR goal-conditioned model") is read
here as: NIAR forecasts the people (fast, and robot-unaware, as the benchmark's replayed people are)
and NAR judges how human-like the robot's plan is among those people. Because the people do not
respond to the plan, it needs no social-influence reward ("an optimal plan might be achievable
even without a direct SIR", the paper's ablation).

Weights: `weights` (default planner/weights/<model>.pt) and, for the goals, `goal_weights`
(default planner/weights/niar.pt); a missing file is a `WeightsNotFound` (both a ParameterError and
a FileNotFoundError) naming the path and how to make it. Models run in float32 without gradients.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from planner.api import OccupancyGrid, ParameterError
from planner.models import common
from planner.models.data import OBS_STEPS, STEP_S
from planner.models.goals import compute_human_goals
from planner.models.nar import NAR, NARScene, same_without
from planner.models.niar import NIAR, NIARScene
from planner.params import require
from planner.predict import PeopleScene, Prediction, clip_goal
from planner.registry import register_predictor
from planner.settings import WeightsNotFound, learned_params

WEIGHTS_DIR = Path(__file__).resolve().parent / "weights"
RewardMap = Callable[[torch.Tensor], torch.Tensor]  # (A, S, T, 2) world states -> (A, S) nats


def default_weights(model: str) -> Path:
    """planner/weights/<model>.pt, where the shipped weights live."""
    return WEIGHTS_DIR / f"{model}.pt"


def _load(cls: type, path: str, model: str, where: str, param: str) -> Any:
    """`cls.load` of `path` ("" = the shipped weights), or WeightsNotFound saying how to get them;
    a file that is not such weights (corrupt, another kind or version, other shapes) is a
    ParameterError naming the parameter and the file, so the twin reports it as bad input."""
    file = Path(path) if path else default_weights(model)
    if not file.is_file():
        raise WeightsNotFound(
            f"{where}: {model} weights not found at {file}; train them with "
            f"`twin train {model} --out {file}` or set the predictor parameter {param}: PATH"
        )
    try:
        return cls.load(file)
    except ValueError as e:  # load_payload / load_state name the file and what is wrong with it
        raise ParameterError(f"{where}: predictor parameter {param}: {e}") from e


# ---- the reward map of ComputeHumanGoals (planner.models.goals) ----


def static_map_reward(grid: OccupancyGrid | None, penalty: float) -> RewardMap | None:
    """The reward map f_c of ComputeHumanGoals from a static occupancy grid, in the form
    `planner.models.goals.compute_human_goals` takes: states (A, S, T, 2) world -> (A, S), the sum
    over the horizon of -penalty for every state inside an occupied cell (0 elsewhere, also outside
    the grid). None without a grid or without a penalty."""
    if grid is None or penalty == 0.0:
        return None
    occupied = torch.from_numpy(np.array(grid.occupied, dtype=bool))
    origin = torch.tensor(np.array(grid.origin_xy, dtype=float), dtype=torch.float32)
    res = float(grid.resolution_m)
    rows, cols = occupied.shape

    def reward(states: torch.Tensor) -> torch.Tensor:
        cell = torch.floor((states - origin) / res).long()
        c, r = cell[..., 0], cell[..., 1]
        inside = (c >= 0) & (c < cols) & (r >= 0) & (r < rows)
        hit = occupied[r.clamp(0, rows - 1), c.clamp(0, cols - 1)] & inside
        return hit.sum(dim=-1).to(states.dtype) * -penalty

    return reward


# ---- shared parameters and the joint scene ----


def joint_history(scene: PeopleScene) -> tuple[torch.Tensor, torch.Tensor]:
    """The robot (agent 0) and the scene's people as one observed scene of the models' shape.

    Returns hist (1 + H, OBS_STEPS, 2) world, oldest first, and valid (1 + H, OBS_STEPS). The people's
    history is taken as the models were trained (planner.models.data): a shorter one is padded at
    the old end with zeros marked invalid, a longer one keeps its last OBS_STEPS samples. Its spacing
    must be the models' STEP_S (`history_dt_s`, checked when the planner is built). The robot's
    history is the observation's (`robot_xy_history_world`, its last OBS_STEPS samples) where it is
    valid; its unobserved samples (invalid, missing, or no history given) are the pose extrapolated
    backwards at the current velocity v along the heading (exact for a robot that has driven
    straight at constant speed). All robot samples are valid for the models.
    """
    people_xy, people_valid = scene.history_xy[:, -OBS_STEPS:], scene.history_valid[:, -OBS_STEPS:]
    missing = OBS_STEPS - people_xy.shape[1]
    if missing:
        people_xy = torch.cat([people_xy.new_zeros(people_xy.shape[0], missing, 2), people_xy], dim=1)
        people_valid = torch.cat([people_valid.new_zeros(people_valid.shape[0], missing), people_valid], dim=1)
    dtype = scene.position.dtype
    x, y, yaw = scene.robot_state
    v = scene.robot_velocity[0]
    lag = torch.arange(OBS_STEPS - 1, -1, -1, dtype=dtype) * STEP_S  # (O,) seconds before now
    robot = torch.stack([x - v * torch.cos(yaw) * lag, y - v * torch.sin(yaw) * lag], dim=-1)
    obs = scene.observation
    if obs.robot_xy_history_world is not None:
        seen_xy = torch.as_tensor(np.asarray(obs.robot_xy_history_world, dtype=float)[-OBS_STEPS:], dtype=dtype)
        seen = torch.as_tensor(np.asarray(obs.robot_history_valid, dtype=bool)[-OBS_STEPS:])
        tail = robot[OBS_STEPS - len(seen) :]  # a shorter history covers the newest samples
        robot[OBS_STEPS - len(seen) :] = torch.where(seen.unsqueeze(-1), seen_xy, tail)
    hist = torch.cat([robot.unsqueeze(0), people_xy], dim=0)
    valid = torch.cat([torch.ones(1, OBS_STEPS, dtype=torch.bool), people_valid], dim=0)
    return hist, valid


def joint_velocity(scene: PeopleScene) -> torch.Tensor:
    """(1 + H, 2) world m/s: the robot's velocity now (v along its heading) and the people's tracked
    velocities, in `joint_history`'s order; read by a NIAR with `velocity_input`."""
    v, yaw = scene.robot_velocity[0], scene.robot_state[2]
    robot = torch.stack([v * torch.cos(yaw), v * torch.sin(yaw)]).to(scene.velocity.dtype)
    return torch.cat([robot[None], scene.velocity], dim=0)


def plan_steps(start_xy: torch.Tensor, plans_xy: torch.Tensor) -> torch.Tensor:
    """(K, T, 2) world displacements of each plan's steps, from (2,) the start and (K, T, 2) positions."""
    prev = torch.cat([start_xy.expand(plans_xy.shape[0], 1, 2), plans_xy[:, :-1]], dim=1)
    return plans_xy - prev


class _LearnedPredictor:
    """What the learned predictors share: parameters, the goal model, the joint scene, the goals."""

    name = "learned"
    history_dt_s = STEP_S  # the models' observation: samples one model step apart
    conditioned = False
    provides_log_likelihood = True
    provides_unconditioned = False

    def __init__(self, step_s: float, horizon_steps: int, **params: Any) -> None:
        self.params = learned_params(self.name, step_s, horizon_steps, params)
        self.horizon = int(horizon_steps)
        self.goal_model: NIAR = self._goal_model()
        self._goals: torch.Tensor | None = None  # (A, 2) world, agent 0 the robot
        self._grid: OccupancyGrid | None = None
        self._reward: RewardMap | None = None

    def _goal_model(self) -> NIAR:
        return _load(NIAR, self.params.goal_weights, "niar", self.name, "goal_weights")

    def _begin_goals(self, scene: PeopleScene, niar_scene: NIARScene) -> torch.Tensor:
        """(A, 2) goals: ComputeHumanGoals for the people, the local goal (at least
        `robot_goal_min_m` away) for the robot."""
        grid = scene.observation.static_map
        if grid is not self._grid:  # the twin hands over the same grid every step: convert it once
            self._grid, self._reward = grid, static_map_reward(grid, self.params.goal_map_penalty)
        if scene.count:
            goals = compute_human_goals(
                self.goal_model, niar_scene, self.params.goal_samples, scene.generator, self._reward
            )
        else:
            goals = torch.zeros(1, 2, dtype=scene.position.dtype)
        goals = goals.clone()
        robot = scene.robot_state[:2].double().numpy()
        goal = clip_goal(robot, scene.robot_goal.double().numpy(), self.params.robot_goal_min_m, math.inf)
        goals[0] = torch.as_tensor(goal, dtype=goals.dtype)
        return goals

    @property
    def goals(self) -> torch.Tensor:
        """(A, 2) the current planning step's goals (agent 0: the robot), after `begin`."""
        if self._goals is None:
            raise RuntimeError(f"{self.name}: goals read before begin")
        return self._goals


# ---- NAR ----


@register_predictor("nar")
class NARPredictor(_LearnedPredictor):
    """Best response under NAR (module docstring); `LearnedParams` are its parameters."""

    name = "nar"
    conditioned = True
    provides_unconditioned = True

    def __init__(self, step_s: float, horizon_steps: int, **params: Any) -> None:
        super().__init__(step_s, horizon_steps, **params)
        self.model: NAR = _load(NAR, self.params.weights, "nar", self.name, "weights")
        self._scene: NARScene | None = None
        self._unconditioned: torch.Tensor | None = None
        self._fixed_mask: torch.Tensor | None = None

    @torch.no_grad()
    def begin(self, scene: PeopleScene) -> None:
        """Encode the joint scene and compute the goals (the robot-free forecast waits for `predict`:
        GCBC and DWA never ask for it)."""
        hist, valid = joint_history(scene)
        self._hist, self._valid = hist, valid
        self._scene = self.model.encode_scene(hist, valid)
        self._goals = self._begin_goals(
            scene, self.goal_model.encode_scene(hist, valid, velocity=joint_velocity(scene))
        )
        self._unconditioned = None
        self._fixed_mask = torch.zeros(1 + scene.count, dtype=torch.bool)
        self._fixed_mask[0] = True
        # the robot-free forecast as one more column of the plans' rollout where that is exact:
        # no neighbour slot the robot holds would go to another person without it (same_without)
        self._fold = scene.count > 0 and same_without(self._scene, self._fixed_mask)

    def _robot_free(self) -> torch.Tensor:
        """(T, H, 2) the people's most likely forecast without the robot (phi4's counterfactual), as a
        rollout of its own: where the robot holds a neighbour slot that a person would give to
        someone else without it (`same_without` false), which `predict`'s hidden column cannot do."""
        if self._unconditioned is None:
            if self._hist.shape[0] > 1:
                alone = self.model.encode_scene(self._hist[1:], self._valid[1:])
                self._unconditioned = self.model.rollout(alone, self._goals[1:], 1, self.horizon)[0][0]
            else:
                self._unconditioned = torch.zeros(self.horizon, 0, 2, dtype=self._hist.dtype)
        return self._unconditioned

    @torch.no_grad()
    def predict(self, scene: PeopleScene, robot_plans: torch.Tensor) -> Prediction:
        """Roll NAR over the joint state with agent 0 fixed to each plan: (K, T, H, 2), phi3, phi4."""
        if self._scene is None:
            raise RuntimeError("nar: predict called before begin")
        k, t_len = robot_plans.shape[:2]
        a = scene.count + 1
        columns = k + 1 if self._fold else k
        fixed = robot_plans.new_zeros(columns, t_len, a, 2)
        fixed[:k, :, 0] = robot_plans[..., :2]
        noise = None
        if self.params.stochastic:  # sampled responses: a draw per plan, person and step
            noise = torch.randn(columns, t_len, a, 2, generator=scene.generator, dtype=fixed.dtype)
            noise[k:] = 0.0  # phi4's robot-free baseline stays the most likely, as `_robot_free`'s
        if not self._fold:
            xy, ll = self.model.rollout(self._scene, self._goals, k, t_len, noise, fixed, self._fixed_mask)
            return Prediction(xy=xy[:, :, 1:], log_likelihood=ll[:, 0], xy_unconditioned=self._robot_free()[:t_len])
        # the last column's robot path (zeros) does not matter: nobody sees the robot there
        xy, ll = self.model.rollout(
            self._scene, self._goals, columns, t_len, noise, fixed, self._fixed_mask, alone=self._fixed_mask
        )
        if self._unconditioned is None or self._unconditioned.shape[0] < t_len:
            # the first call's, so that phi4 has one baseline per planning step (CEM calls 3 times)
            self._unconditioned = xy[k, :, 1:]
        return Prediction(xy=xy[:k, :, 1:], log_likelihood=ll[:k, 0], xy_unconditioned=self._unconditioned[:t_len])

    @torch.no_grad()
    def joint_mode(self, steps: int) -> torch.Tensor:
        """(steps, 1 + H, 2) world: every agent's most likely path under NAR, the robot (agent 0) too."""
        if self._scene is None:
            raise RuntimeError("nar: joint_mode called before begin")
        return self.model.rollout(self._scene, self._goals, 1, steps)[0][0]


# ---- NIAR ----


class _NIARForecast(_LearnedPredictor):
    """The NIAR part of `niar` and `hybrid`: one encoding, goals, the most likely forecast."""

    def __init__(self, step_s: float, horizon_steps: int, **params: Any) -> None:
        super().__init__(step_s, horizon_steps, **params)
        self.niar: NIAR = self._forecast_model()
        require(
            horizon_steps <= self.niar.config.horizon,
            self.name,
            f"horizon_steps {horizon_steps} exceeds the NIAR's horizon {self.niar.config.horizon}",
        )
        self._forecast: torch.Tensor | None = None  # (T, H, 2)
        self._joint: torch.Tensor | None = None  # (T, 1 + H, 2) every agent's most likely path

    def _forecast_model(self) -> NIAR:  # pragma: no cover - abstract
        raise NotImplementedError

    def _begin_niar(self, scene: PeopleScene) -> tuple[torch.Tensor, torch.Tensor, NIARScene]:
        """Encode, set the goals, decode every agent's path in one pass: the most likely (z = 0), or
        with `stochastic` the people's from one draw of z (the robot agent's row stays at z = 0).

        The pass is `NIAR.sample_scene` written out (at z = 0 the actions are the means, tested equal
        to it), so that the robot agent's conditionals (phi3) come from the same pass.
        """
        hist, valid = joint_history(scene)
        vel = joint_velocity(scene)
        self._start = scene.robot_state[:2]
        niar_scene = self._encode(self.niar, hist, valid, vel)
        goal_scene = niar_scene if self.goal_model is self.niar else self._encode(self.goal_model, hist, valid, vel)
        self._goals = self._begin_goals(scene, goal_scene)
        goal_local = common.to_frames((self._goals - niar_scene.origin)[:, None], niar_scene.rot)[:, 0]  # (A, 2)
        self._cond = self.niar.conditioning(niar_scene.context, goal_local)  # (A, d)
        z = torch.zeros(scene.count + 1, self.horizon, 2, dtype=hist.dtype)
        if self.params.stochastic:  # one drawn forecast of the people; the robot agent's row stays at z = 0
            z[1:] = torch.randn(scene.count, self.horizon, 2, generator=scene.generator, dtype=hist.dtype)
        mu, (l11, l21, l22) = self.niar.decode(self._cond, z)
        self._mode = (mu[:1], l11[:1], l21[:1], l22[:1])  # the robot's: (1, T, 2), (1, T) x 3
        self._rot = niar_scene.rot[0]  # (2, 2) world -> robot agent frame
        self._origin = niar_scene.origin[0]  # (2,) world, the robot agent's frame origin
        actions = mu + common.colour(z, l11, l21, l22)  # = mu at z = 0
        world = common.to_frames(actions.cumsum(1), niar_scene.rot.transpose(1, 2)) + niar_scene.origin[:, None]
        self._joint = world.transpose(0, 1)  # (T, A, 2)
        self._forecast = self._joint[:, 1:]
        return hist, valid, niar_scene

    def _encode(self, model: NIAR, hist: torch.Tensor, valid: torch.Tensor, vel: torch.Tensor) -> NIARScene:
        """The joint scene's encoding; without `people_see_robot`, the people's rows are those of the
        people encoded alone (each agent's origin and frame are its own history's either way)."""
        joint = model.encode_scene(hist, valid, velocity=vel)
        if self.params.people_see_robot or hist.shape[0] < 2:
            return joint
        alone = model.encode_scene(hist[1:], valid[1:], velocity=vel[1:])
        return NIARScene(joint.origin, joint.rot, torch.cat([joint.context[:1], alone.context]))

    @torch.no_grad()
    def joint_mode(self, steps: int) -> torch.Tensor:
        """(steps, 1 + H, 2) world: every agent's most likely path under the goal-conditioned NIAR
        (agent 0 the robot); steps <= horizon_steps."""
        if self._joint is None:
            raise RuntimeError(f"{self.name}: joint_mode called before begin")
        return self._joint[:steps]

    @torch.no_grad()
    def robot_paths(self, z: torch.Tensor) -> torch.Tensor:
        """(K, T, 2) world positions after steps 1..T: the robot agent's paths that the
        goal-conditioned NIAR decodes from latent draws z (K, T, 2), toward the robot's goal, given
        this planning step's observed people (z = 0: its most likely path, `joint_mode`'s agent 0). What a
        CEM over the latent space (`cem`'s space: latent) samples."""
        if self._joint is None:
            raise RuntimeError(f"{self.name}: robot_paths called before begin")
        mu, (l11, l21, l22) = self.niar.decode(self._cond[:1].expand(z.shape[0], -1), z)
        steps = mu + common.colour(z, l11, l21, l22)  # (K, T, 2) robot agent frame
        return steps.cumsum(1) @ self._rot + self._origin


@register_predictor("niar")
class NIARPredictor(_NIARForecast):
    """Goal-conditioned NIAR forecast, NIAR density of the plan (module docstring)."""

    name = "niar"

    def _goal_model(self) -> NIAR:
        # one set of NIAR weights serves goal-free and goal-conditioned use unless told otherwise
        if self.params.goal_weights in ("", self.params.weights):
            return _load(NIAR, self.params.weights, "niar", self.name, "weights")
        return super()._goal_model()

    def _forecast_model(self) -> NIAR:
        if self.params.goal_weights in ("", self.params.weights):
            return self.goal_model
        return _load(NIAR, self.params.weights, "niar", self.name, "weights")

    @torch.no_grad()
    def begin(self, scene: PeopleScene) -> None:
        """Encode, draw the goal samples, decode the forecast and the robot's conditionals at z = 0."""
        self._begin_niar(scene)

    @torch.no_grad()
    def predict(self, scene: PeopleScene, robot_plans: torch.Tensor) -> Prediction:
        """The forecast (an expanded view) and the NIAR log-density of each plan (K,)."""
        if self._forecast is None:
            raise RuntimeError("niar: predict called before begin")
        k, t_len = robot_plans.shape[:2]
        steps = plan_steps(self._start, robot_plans[..., :2]) @ self._rot.T  # (K, T, 2) robot agent frame
        mu, l11, l21, l22 = (x[:, :t_len] for x in self._mode)
        for _ in range(self.params.likelihood_passes - 1):
            z = common.whiten(steps - mu, l11, l21, l22)
            mu, (l11, l21, l22) = self.niar.decode(self._cond[:1].expand(k, -1), z)
        ll = common.gaussian_log_prob(steps, mu, l11, l21, l22).sum(dim=1)
        forecast = self._forecast[:t_len]
        return Prediction(xy=forecast.unsqueeze(0).expand(k, *forecast.shape), log_likelihood=ll)


# ---- hybrid ----


@register_predictor("hybrid")
class HybridPredictor(_NIARForecast):
    """NIAR forecasts the people, NAR scores the plan among them (module docstring)."""

    name = "hybrid"

    def __init__(self, step_s: float, horizon_steps: int, **params: Any) -> None:
        super().__init__(step_s, horizon_steps, **params)
        self.model: NAR = _load(NAR, self.params.weights, "nar", self.name, "weights")
        self._scene: NARScene | None = None

    def _forecast_model(self) -> NIAR:
        return self.goal_model  # `weights` names the NAR; the NIAR (goal_weights) forecasts and sets goals

    @torch.no_grad()
    def begin(self, scene: PeopleScene) -> None:
        """NIAR forecast and goals, and the NAR encoding of the same joint scene."""
        hist, valid, _ = self._begin_niar(scene)
        self._scene = self.model.encode_scene(hist, valid)
        self._fixed_mask = torch.ones(scene.count + 1, dtype=torch.bool)

    @torch.no_grad()
    def predict(self, scene: PeopleScene, robot_plans: torch.Tensor) -> Prediction:
        """The NIAR forecast for every plan and the NAR log-likelihood of each plan among it."""
        if self._scene is None or self._forecast is None:
            raise RuntimeError("hybrid: predict called before begin")
        k, t_len = robot_plans.shape[:2]
        forecast = self._forecast[:t_len].unsqueeze(0).expand(k, t_len, scene.count, 2)
        fixed = torch.cat([robot_plans[..., :2].unsqueeze(2), forecast], dim=2)
        _, ll = self.model.rollout(self._scene, self._goals, k, t_len, None, fixed, self._fixed_mask)
        return Prediction(xy=forecast, log_likelihood=ll[:, 0])
