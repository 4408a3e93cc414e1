"""What MPPI and CEM share: one planning step's problem, batched evaluation of plans, PlanInfo.

Per planning step (`SamplingCore.prepare`, once):
  people: the `max_people` nearest within `people_radius_m` (`predict.select_people`);
  sub-goal: on the global plan, velocity-adaptive (`globalplan.GlobalPlanner`); the local goal is
      the sub-goal with its distance clipped to [goal_min_m, goal_max_m] (the final goal is never
      pushed past itself);
  predictor.begin(scene); the local costmap from the scan (minus those people) and the static map.
Per batch of K requested action sequences (`SamplingCore.evaluate`, once per iteration):
  DynamicWindowClipping per sample and step (the clipped velocity is the next step's current one),
  unicycle rollout, prediction given the plans, every critic -> per-term (K,) costs and their sum.

Everything in the batch path is float32 on the CPU, with no Python loop over K: torch tensors, and
compiled loops where eager passes cost more than their arithmetic (the window clipping, sequential
over T by definition, `planner.dynamics_kernel`; phi1's map points, `planner.costmap_kernel`; phi2,
`planner.collision_kernel`), each tested against the eager expression it replaced.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from planner.api import Command, Observation, PlanInfo, PlannerContext
from planner.costmap import CostmapBuilder, LocalCostmap, remove_near, scan_points_world
from planner.critics import Critic, CriticContext, build_critics
from planner.globalplan import GlobalPlanner
from planner.params import from_kwargs
from planner.predict import (
    PeopleScene,
    Prediction,
    Predictor,
    build_scene,
    clip_goal,
    planning_predictor,
    select_people,
)
from planner.progress import StallWatch
from planner.settings import LocalPlanParams, SamplingParams
from planner.torch_dynamics import TorchDynamics

DTYPE = torch.float32


@dataclass(frozen=True)
class Problem:
    """One planning step's inputs, prepared once and shared by every iteration."""

    obs: Observation
    start: torch.Tensor  # (3,) world pose
    velocity: torch.Tensor  # (2,) measured (v_mps, w_radps)
    scene: PeopleScene
    costmap: LocalCostmap
    goal: torch.Tensor  # (2,) local goal (world)
    subgoal_xy: np.ndarray  # (2,) the sub-goal on the global path (before the distance clip)
    goal_distance_m: float  # to the final goal
    arrived: bool


@dataclass(frozen=True)
class Evaluation:
    """K evaluated plans."""

    actions: torch.Tensor  # (K, T, 2) feasible actions (after DynamicWindowClipping)
    states: torch.Tensor  # (K, T, 3)
    prediction: Prediction
    terms: dict[str, torch.Tensor]  # critic name -> (K,) cost
    total: torch.Tensor  # (K,) sum of the terms


def roll(mean: torch.Tensor, shift_steps: float, terminal: str) -> torch.Tensor:
    """The rolling operator (paper, Algorithm 2), generalised to a fractional shift.

    Args:
        mean: (T, 2) the previous plan's means.
        shift_steps: how many plan steps have elapsed since it was made (control period / step).
        terminal: "zero": what lies past the end is 0 (the paper's mu_{T-1} <- 0); "repeat": the
            last mean.

    Returns:
        (T, 2): new[t] = mean at time t + shift_steps, linearly interpolated. For shift 1 this is
        exactly the paper's mu_t <- mu_{t+1} (t < T-1), mu_{T-1} <- 0.
    """
    t_len = mean.shape[0]
    tail = torch.zeros_like(mean[:1]) if terminal == "zero" else mean[-1:]
    pad = int(math.ceil(shift_steps)) + 1
    extended = torch.cat([mean, tail.expand(pad, -1)], dim=0)  # (T + pad, 2)
    position = torch.arange(t_len, dtype=mean.dtype) + shift_steps
    lo = torch.floor(position).long()
    frac = (position - lo.to(mean.dtype)).unsqueeze(-1)
    return extended[lo] * (1.0 - frac) + extended[lo + 1] * frac


@contextlib.contextmanager
def torch_threads(threads: int) -> Iterator[None]:
    """Run the body with `threads` torch intra-op threads (0: unchanged), then restore the setting.

    torch's thread count is process-wide; setting and restoring it costs about a microsecond, so a
    planner can use one thread for its small batches without changing it for anyone else.
    """
    before = torch.get_num_threads()
    if threads == 0 or threads == before:
        yield
        return
    torch.set_num_threads(threads)
    try:
        yield
    finally:
        torch.set_num_threads(before)


@dataclass(frozen=True)
class LocalScene:
    """One planning step's people and goals, as `LocalSceneBuilder.prepare` chose them."""

    scene: PeopleScene
    index: np.ndarray  # (H,) rows of the observation's people, nearest first
    subgoal_xy: np.ndarray  # (2,) on the global path, before the distance clip
    local_goal_xy: np.ndarray  # (2,) the sub-goal with its distance clipped to [goal_min_m, goal_max_m]
    goal_distance_m: float  # to the final goal


class LocalSceneBuilder:
    """Builds each planning step's `LocalScene`, what every planner with people and a sub-goal does
    first (`mppi`, `cem`, `gcbc`): with the episode's generator, the global plan (built for the
    robot radius the observations carry), the sub-goal and local goal, the selected people, and the
    predictor started on them. Not a planner: it chooses no command.

    Args:
        name: the planner's registered name (for messages).
        params: its validated `LocalPlanParams`.
        predictor: the people predictor it plans with.
    """

    def __init__(self, name: str, params: LocalPlanParams, predictor: Predictor) -> None:
        self.params = params
        self.predictor = predictor
        self.global_params = params.global_plan_params(name)
        self.generator = torch.Generator()
        self._global: GlobalPlanner | None = None
        self._radius: float | None = None

    def reset(self, seed: int) -> None:
        """A new episode: the generator from `seed`, no global path."""
        self.generator.manual_seed(int(seed) % (2**63))
        if self._global is not None:
            self._global.reset()

    def prepare(self, obs: Observation, pose: np.ndarray, v_mps: float) -> LocalScene:
        """Sub-goal, local goal, people and `predictor.begin` for one planning step (pose (3,) world)."""
        p = self.params
        if self._radius != obs.robot_radius_m or self._global is None:
            # built on the first observation: the robot radius comes with the observations
            self._global = GlobalPlanner(self.global_params, float(obs.robot_radius_m))
            self._radius = obs.robot_radius_m
        goal = np.asarray(obs.goal_world, dtype=float)
        subgoal, is_goal = self._global.subgoal(pose[:2], v_mps, goal, obs.static_map)
        local_goal = clip_goal(pose[:2], subgoal, 0.0 if is_goal else p.goal_min_m, p.goal_max_m)
        index = select_people(obs, p.max_people, p.people_radius_m)
        scene = build_scene(obs, index, local_goal, p.step_s, p.horizon_steps, self.generator, DTYPE)
        self.predictor.begin(scene)
        return LocalScene(scene, index, subgoal, local_goal, float(np.hypot(*(goal - pose[:2]))))


class SamplingCore:
    """Problem preparation, batched evaluation and reporting for a sampling planner.

    Args:
        name: the planner's registered name (for messages).
        params: validated shared settings.
        context: the robot's limits and the control period.
    """

    def __init__(self, name: str, params: SamplingParams, context: PlannerContext) -> None:
        self.name = name
        self.params = params
        self.limits = context.limits
        self.control_period_s = float(context.control_period_s)
        self.dynamics = TorchDynamics(context.limits, params.step_s, params.rollout, DTYPE)  # type: ignore[arg-type]
        # the command must be feasible over one control period, not one plan step
        self.control = TorchDynamics(context.limits, self.control_period_s, "exact", DTYPE)
        self.predictor = planning_predictor(
            params.predictor, params.step_s, params.horizon_steps, params.predictor_params, context.history_dt_s
        )
        self.critics: list[Critic] = build_critics(params.critics, self.predictor, name)
        self.costmap_params = params.costmap_params(name)
        self.scenes = LocalSceneBuilder(name, params, self.predictor)
        self.generator = self.scenes.generator  # the episode's one stream: goals and samples
        self.std = torch.tensor([params.noise_v_mps, params.noise_w_radps], dtype=DTYPE)
        self._shared_people = not self.predictor.conditioned  # one forecast for all plans
        self.reach_m = self.limits.v_max_mps * params.horizon_steps * params.step_s
        self.shift_steps = self.control_period_s / params.step_s
        # evenly spread sample indices for PlanInfo.samples_world
        n_log = min(params.max_logged_samples, params.samples)
        self._logged = torch.linspace(0, params.samples - 1, n_log).round().long().unique()
        self._builder: CostmapBuilder | None = None

    # ---- episode state ----

    def reset(self, seed: int) -> None:
        """A new episode: the generator from `seed`, no global path."""
        self.scenes.reset(seed)

    def _costmap_builder(self, robot_radius_m: float) -> CostmapBuilder:
        # built on the first observation: the robot radius comes with the observations
        if self._builder is None or self._builder.robot_radius_m != robot_radius_m:
            self._builder = CostmapBuilder(self.costmap_params, robot_radius_m, self.reach_m)
        return self._builder

    def threads(self) -> contextlib.AbstractContextManager[None]:
        """Context: run with `params.threads` torch intra-op threads, then restore (`torch_threads`)."""
        return torch_threads(self.params.threads)

    # ---- one planning step ----

    def prepare(self, obs: Observation) -> Problem:
        """Select people, choose the sub-goal, start the predictor and build the costmap."""
        p = self.params
        pose = np.asarray(obs.pose_world, dtype=float)
        velocity = np.asarray(obs.velocity, dtype=float)
        if pose.shape != (3,) or not np.isfinite(pose).all():
            raise ValueError(f"{self.name}: obs.pose_world must be 3 finite numbers, got {obs.pose_world!r}")
        if velocity.shape != (2,) or not np.isfinite(velocity).all():
            raise ValueError(
                f"{self.name}: obs.velocity must be 2 finite numbers (v_mps, w_radps), got {obs.velocity!r}"
            )
        builder = self._costmap_builder(float(obs.robot_radius_m))
        local = self.scenes.prepare(obs, pose, float(velocity[0]))
        index = local.index

        points = scan_points_world(pose, obs.scan_points_robot())
        if len(index):
            people_now = np.asarray(obs.people_xy_world, dtype=float)[index, -1]
            points = remove_near(points, people_now, obs.person_radius_m + self.costmap_params.people_clearance_m)
        costmap = builder.build(pose[:2], points, obs.static_map)
        return Problem(
            obs=obs,
            start=torch.as_tensor(pose, dtype=DTYPE),
            velocity=torch.as_tensor(velocity, dtype=DTYPE),
            scene=local.scene,
            costmap=costmap,
            goal=torch.as_tensor(local.local_goal_xy, dtype=DTYPE),
            subgoal_xy=local.subgoal_xy,
            goal_distance_m=local.goal_distance_m,
            arrived=local.goal_distance_m <= p.goal_tolerance_m,
        )

    def evaluate(self, problem: Problem, requested: torch.Tensor) -> Evaluation:
        """Clip, roll out, predict and score K requested action sequences (K, T, 2)."""
        t_len = self.params.horizon_steps
        if requested.ndim != 3 or requested.shape[1:] != (t_len, 2):
            raise ValueError(f"{self.name}: requested actions must be (K, {t_len}, 2), got {tuple(requested.shape)}")
        actions = self.dynamics.clip_sequence(requested, problem.velocity)
        states = self.dynamics.rollout(problem.start, actions)
        prediction = self.predictor.predict(problem.scene, states)
        h = problem.scene.count
        if prediction.xy.shape != (requested.shape[0], t_len, h, 2):
            raise ValueError(
                f"{self.name}: predictor {self.predictor.name!r} returned xy of shape "
                f"{tuple(prediction.xy.shape)}, expected (K, T, H, 2) = "
                f"({requested.shape[0]}, {t_len}, {h}, 2)"
            )
        people = prediction.xy[:1] if self._shared_people else prediction.xy
        ctx = CriticContext(
            actions=actions,
            start=problem.start,
            states=states,
            people_now=problem.scene.position,
            people=people,
            goal=problem.goal,
            costmap=problem.costmap,
            prediction=prediction,
            substeps=self.params.substeps,
        )
        terms = {critic.name: critic(ctx) for critic in self.critics}
        total = torch.zeros(requested.shape[0], dtype=DTYPE)
        for cost in terms.values():
            total = total + cost
        return Evaluation(actions, states, prediction, terms, total)

    # ---- results ----

    def command(self, problem: Problem, first_action: torch.Tensor) -> Command:
        """The first action, clipped into the window reachable within one control period."""
        cmd = self.control.clip(first_action, problem.velocity)
        return Command(v_mps=float(cmd[0]), w_radps=float(cmd[1]))

    def brake(self, problem: Problem) -> tuple[Command, PlanInfo]:
        """At the goal: brake as hard as the window allows."""
        cmd = self.command(problem, torch.zeros(2, dtype=DTYPE))
        return cmd, PlanInfo(diagnostics={"arrived": 1.0, "goal_distance_m": problem.goal_distance_m})

    def report(
        self, problem: Problem, ev: Evaluation, weights: torch.Tensor, mean: torch.Tensor, extra: dict[str, float]
    ) -> tuple[Command, PlanInfo]:
        """Command and PlanInfo for the chosen mean plan (T, 2), given the last evaluation and weights.

        cost_terms: the expected cost of each term under `weights` (the quantity the update acted
        on), and their sum as "total".
        """
        # The mean is a convex combination of feasible sequences, hence feasible itself (the window
        # constraints are convex): it is rolled out as it is (tests check it stays within limits).
        plan = self.dynamics.rollout(problem.start, mean.unsqueeze(0))[0]
        cost_terms = {name: float((weights * cost).sum()) for name, cost in ev.terms.items()}
        cost_terms["total"] = float(sum(cost_terms.values()))
        logged = self._logged
        # the heaviest plan, the cheapest among equal weights (CEM's elites all weigh 1 / E)
        heaviest = weights == weights.max()
        best = int(torch.argmin(torch.where(heaviest, ev.total, torch.full_like(ev.total, math.inf))))
        prediction = ev.prediction.xy[best]  # (T, H, 2)
        diagnostics = {
            "people": float(problem.scene.count),
            "effective_samples": float(1.0 / (weights * weights).sum()),
            "max_weight": float(weights[best]),
            "best_total": float(ev.total[best]),
            "subgoal_x_m": float(problem.subgoal_xy[0]),
            "subgoal_y_m": float(problem.subgoal_xy[1]),
            "local_goal_x_m": float(problem.goal[0]),
            "local_goal_y_m": float(problem.goal[1]),
            "goal_distance_m": problem.goal_distance_m,
            **extra,
        }
        info = PlanInfo(
            cost_terms=cost_terms,
            plan_world=plan.numpy().astype(float),
            samples_world=ev.states[logged].numpy().astype(float),
            sample_weights=weights[logged].numpy().astype(float),
            predictions_world=prediction.permute(1, 0, 2).numpy().astype(float),
            prediction_ids=problem.scene.ids.copy(),
            prediction_dt_s=float(self.params.step_s),
            diagnostics=diagnostics,
        )
        return self.command(problem, mean[0]), info


class SamplingPlanner:
    """What `mppi` and `cem` share around their update: parameters, the warm-started mean, the
    episode reset, the torch thread setting, braking at the goal, reporting and the rolling operator.

    Subclasses set `name` and `params_class` and implement `optimise`.
    """

    name = "sampling"
    params_class: type = SamplingParams

    def __init__(self, context: PlannerContext, **params: Any) -> None:
        self.params = parse(self.params_class, params, self.name)
        self.core = SamplingCore(self.name, self.params, context)
        p = self.params
        self._shape = (p.samples, p.horizon_steps, 2)
        self._mean = torch.zeros(p.horizon_steps, 2, dtype=DTYPE)
        self.stall = StallWatch(p.stuck_after_s)

    @property
    def mean(self) -> torch.Tensor:
        """(T, 2) the policy means the next call starts from (a copy)."""
        return self._mean.clone()

    @property
    def predictor(self) -> Predictor:
        """The people predictor this planner was built with."""
        return self.core.predictor

    def reset(self, seed: int) -> None:
        """A new episode: generator from `seed`, means back to zero (the paper's initial mu)."""
        self.core.reset(seed)
        self.stall.reset()
        self._mean.zero_()

    def plan(self, obs: Observation) -> tuple[Command, PlanInfo]:
        """One update; returns the mean's first action (window-clipped) and the PlanInfo. Does not modify `obs`."""
        with self.core.threads():
            problem = self.core.prepare(obs)
            if problem.arrived:
                self._mean.zero_()
                return self.core.brake(problem)
            start = self._mean if self.params.warm_start else torch.zeros_like(self._mean)
            mean, ev, weights, extra = self.optimise(problem, start)
            cmd, info = self.core.report(problem, ev, weights, mean, extra)
            self._mean = roll(mean, self.core.shift_steps, self.params.terminal)
            self.stall.report(
                info,
                obs,
                cmd,
                problem.goal_distance_m,
                self.params.goal_tolerance_m,
                lambda: (
                    "the best plan found stays put (expected costs "
                    + ", ".join(f"{k} {v:.2f}" for k, v in info.cost_terms.items())
                    + ")"
                ),
            )
            return cmd, info

    def optimise(
        self, problem: Problem, mean: torch.Tensor
    ) -> tuple[torch.Tensor, Evaluation, torch.Tensor, dict[str, float]]:  # pragma: no cover - abstract
        """From the warm-started (T, 2) mean: the new mean, the last evaluation, its (K,) weights and
        extra diagnostics."""
        raise NotImplementedError


def parse(cls: type, params: dict[str, Any], where: str) -> Any:
    """Build and validate a SamplingParams subclass from keyword parameters."""
    return from_kwargs(cls, params, where)
