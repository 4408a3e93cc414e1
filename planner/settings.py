"""Every built-in planner's and people predictor's parameters, in one torch-free module.

The classes follow `planner.params`' idiom (built by `from_kwargs`, checked by their `validate`).
The planners build their parameters from here, and `check` builds the same objects for a planner
name without importing a planner module (all of them import torch), so `twin check` finds a bad
parameter without a run and without torch. What only a built planner can tell (a missing or
unreadable weights file, a NIAR horizon shorter than the plan's) is found when the episode is built.

Presets (`PRESETS`): a learned planner is an existing planner with some parameters preset, merged
under the scenario's own (`merge`); `planner.builtin` registers them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from planner.api import ParameterError
from planner.params import at_most, from_kwargs, key_of, require

# the learned models' step, and so the spacing of the history they observe (planner.models.data
# STEP_S, which a test holds equal)
LEARNED_STEP_S = 0.4


# ---- critics (planner.critics) ----


@dataclass(frozen=True)
class CriticParams:
    """What every critic has (Nav2): cost = weight * raw ** power, or nothing when not enabled."""

    weight: float = 1.0
    power: float = 1.0
    enabled: bool = True


@dataclass(frozen=True)
class CollisionParams(CriticParams):
    """phi2 with the paper's settings: weight 1e3, beta 35 /m, gamma_coll 0.2 m.

    gamma_m is a centre distance: 0.2 m suits the paper's point-distance metrics (coll < 0.21 m);
    with tangible bodies (robot 0.178 m + person 0.2 m) contact starts at 0.378 m. continuous: d is
    the closest approach within each step (true) or the distance at the step end (false, paper).
    """

    weight: float = 1000.0
    beta_per_m: float = 35.0
    gamma_m: float = 0.2
    continuous: bool = True


@dataclass(frozen=True)
class GoalParams(CriticParams):
    """Goal progress; weight 1 per metre and step (the sample spread then spans a few units of
    cost, which suits the paper's temperature of 1)."""


@dataclass(frozen=True)
class MapParams(CriticParams):
    """phi1 with the paper's map weight 1; the cost profile itself is in `CostmapParams`."""


@dataclass(frozen=True)
class ImitationParams(CriticParams):
    """phi3 with the paper's imitation weight 1 (power must be 1: a log-likelihood has either sign)."""


@dataclass(frozen=True)
class SocialParams(CriticParams):
    """phi4; weight 1 until the learned models are tuned."""


# name -> (params class, the predictor capability it needs or None), in the order of the cost terms
CRITIC_PARAMS: dict[str, tuple[type[CriticParams], str | None]] = {
    "map": (MapParams, None),
    "collision": (CollisionParams, None),
    "imitation": (ImitationParams, "provides_log_likelihood"),
    "social": (SocialParams, "provides_unconditioned"),
    "goal": (GoalParams, None),
}


def critic_params(
    config: Mapping[str, Any], capabilities: Mapping[str, bool] | None, where: str
) -> list[tuple[str, CriticParams]]:
    """The enabled critics' parameters, in `CRITIC_PARAMS` order, from `critics:` (name -> dict).

    A critic whose predictor capability is missing (`capabilities`: the predictor's provides_*
    attributes; None: not known, not checked) is left out when it was merely on by default, and
    refused when the configuration asks for it explicitly (`enabled: true`).
    """
    if not isinstance(config, Mapping):
        raise ParameterError(
            f"{where}: critics must be a mapping of critic name -> parameters, got {config!r}", ("critics",)
        )
    unknown = sorted(set(config) - set(CRITIC_PARAMS), key=str)
    if unknown:
        raise ParameterError(
            f"{where}: unknown critic(s) {', '.join(map(str, unknown))}; critics: {', '.join(CRITIC_PARAMS)}",
            ("critics", str(unknown[0])),
        )
    chosen = []
    for name, (params_cls, needs) in CRITIC_PARAMS.items():
        given = config.get(name, {})
        here = f"{where}: critics.{name}"
        params = from_kwargs(params_cls, given, here)
        require(params.weight >= 0, here, f"weight must be >= 0, got {params.weight}")
        require(params.power > 0, here, f"power must be > 0, got {params.power}")
        if name == "imitation":
            require(params.power == 1.0, here, "power must be 1 (a log-likelihood can be negative)", field="power")
        if not params.enabled:
            continue
        if needs is not None and capabilities is not None and not capabilities.get(needs, False):
            if isinstance(given, Mapping) and given.get("enabled") is True:
                raise ParameterError(
                    f"{here}: needs a predictor with {needs.removeprefix('provides_')}; the predictor has none",
                    ("critics", name, "enabled"),
                )
            continue
        chosen.append((name, params))
    return chosen


# ---- maps (planner.costmap, planner.globalplan) ----


@dataclass(frozen=True)
class CostmapParams:
    """Local costmap settings (SI units).

    Attributes:
        resolution_m: cell size. 5 cm keeps a 10 cm wall at least 2 cells thick.
        lethal_cost: cost of a centre position touching an obstacle, per plan step (the same order
            as the people collision weight, 1e3: a wall counts like a person).
        inflation_m: width of the decaying band beyond the lethal distance.
        inflation_cost: cost at the inner edge of that band, per plan step.
        decay_per_m: exponential decay rate of the band (Nav2's cost_scaling_factor).
        safety_margin_m: added to the robot radius for the lethal distance (cells are 5 cm, the
            robot does not follow the plan exactly).
        people_clearance_m: lidar returns within person radius + this of a tracked person are that
            person, not a static obstacle.
        window_margin_m: the window reaches this far beyond the farthest point a plan can reach.
    """

    resolution_m: float = 0.05
    lethal_cost: float = 1000.0
    inflation_m: float = 0.4
    inflation_cost: float = 1.0
    decay_per_m: float = 6.0
    safety_margin_m: float = 0.05
    people_clearance_m: float = 0.15
    window_margin_m: float = 0.3

    def validate(self, where: str) -> None:
        """Raise ParameterError naming the first bad field (`params.from_kwargs` calls it)."""
        require(
            0.005 <= self.resolution_m <= 1.0, where, f"resolution_m must be in [0.005, 1], got {self.resolution_m}"
        )
        for name in (
            "lethal_cost",
            "inflation_m",
            "inflation_cost",
            "decay_per_m",
            "safety_margin_m",
            "people_clearance_m",
            "window_margin_m",
        ):
            require(getattr(self, name) >= 0, where, f"{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True)
class GlobalPlanParams:
    """Global plan and sub-goal settings (SI units).

    Attributes:
        enabled: use the global plan; off, the sub-goal is the goal itself.
        resolution_m: A* cell size (the static map is max-pooled to it).
        clearance_m: the A* grid is inflated by robot radius + this.
        occupied_penalty: extra cost per occupied cell entered, in cells: A* prefers any detour up to
            this long to crossing an inflated cell, and still finds a way out when the robot (or the
            goal) sits inside the inflation.
        lookahead_min_m, lookahead_time_s, lookahead_max_m: the velocity-adaptive look-ahead.
        replan_distance_m: replan when the robot is farther than this from the path.
    """

    enabled: bool = True
    resolution_m: float = 0.1
    clearance_m: float = 0.1
    occupied_penalty: float = 1000.0
    lookahead_min_m: float = 1.0
    lookahead_time_s: float = 3.0
    lookahead_max_m: float = 3.0
    replan_distance_m: float = 1.0

    def validate(self, where: str) -> None:
        """Raise ParameterError naming the first bad field (`params.from_kwargs` calls it)."""
        require(0.01 <= self.resolution_m <= 1.0, where, f"resolution_m must be in [0.01, 1], got {self.resolution_m}")
        for name in ("clearance_m", "occupied_penalty", "lookahead_time_s"):
            require(getattr(self, name) >= 0, where, f"{name} must be >= 0, got {getattr(self, name)}")
        require(self.lookahead_min_m > 0, where, f"lookahead_min_m must be > 0, got {self.lookahead_min_m}")
        require(
            self.lookahead_max_m >= self.lookahead_min_m,
            where,
            f"lookahead_max_m ({self.lookahead_max_m}) must be >= lookahead_min_m ({self.lookahead_min_m})",
        )
        require(self.replan_distance_m > 0, where, f"replan_distance_m must be > 0, got {self.replan_distance_m}")


# ---- people predictors (planner.predict, planner.learned) ----


@dataclass(frozen=True)
class LearnedParams:
    """Parameters of the learned predictors (scenario `predictor_params`).

    Attributes:
        weights: the model's weights file ("" = planner/weights/<model>.pt; hybrid: the NAR's).
        goal_weights: the goal-free NIAR for ComputeHumanGoals ("" = planner/weights/niar.pt).
        goal_samples: trajectories drawn per person by ComputeHumanGoals (paper: N_s = 800 on a
            GPU). The best of N samples is a noisy estimate whatever N, improving slowly
            beyond a few tens (benchmarks/planners.py measures it), while each sample costs a
            decoder pass per person every planning step.
        goal_map_penalty: nats per sample point inside an occupied cell of the static map.
        likelihood_passes: niar only: Jacobi sweeps of the flow inversion for phi3 (module docstring).
        robot_goal_min_m: the robot agent's goal is the planner's local goal moved out along its ray
            to at least this distance. The models learned goals 12 steps ahead (hindsight); given
            a final goal close by, they make the robot arrive as a person does, slowing down and
            standing short of it. The planner's own goal critic still sees the true goal.
        stochastic: forecast drawn people, not their most likely paths (the paper's "-ST"
            ablations): NAR's people respond to each plan with actions sampled from the policy
            (a draw per plan, person and step), NIAR's people are decoded from one noise draw
            z ~ N(0, I) per planning step instead of z = 0 (the robot agent's conditionals, phi3,
            stay at z = 0). The draws come from the planner's seeded stream.
        people_see_robot: niar and hybrid: the people's forecast and their goals pool over the robot
            as one more neighbour (true), or come from the people encoded without it (false), as
            the paper's NIAR people, "unaffected by any agent", and the bench's replayed people, who
            ignore the robot. The robot agent's own context (phi3) sees the people either way. NAR
            (best response) always sees the robot: that is what it models.
    """

    weights: str = ""
    goal_weights: str = ""
    goal_samples: int = 16
    goal_map_penalty: float = 10.0
    likelihood_passes: int = 1
    robot_goal_min_m: float = 3.0
    stochastic: bool = False
    people_see_robot: bool = True


class WeightsNotFound(ParameterError, FileNotFoundError):
    """A learned model's weights file is missing: a bad planner parameter (the twin reports it at the
    scenario's `planner` entry, exit status 2) and a missing file, whichever the caller catches."""


def learned_params(name: str, step_s: float, horizon_steps: int, params: dict[str, Any]) -> LearnedParams:
    """The learned predictor `name`'s parameters for plans of `horizon_steps` steps of `step_s` s."""
    p = from_kwargs(LearnedParams, params, name)
    require(p.goal_samples >= 1, name, f"goal_samples must be >= 1, got {p.goal_samples}")
    require(p.goal_map_penalty >= 0, name, f"goal_map_penalty must be >= 0, got {p.goal_map_penalty}")
    require(p.robot_goal_min_m >= 0, name, f"robot_goal_min_m must be >= 0, got {p.robot_goal_min_m}")
    require(
        name != "nar" or p.people_see_robot,
        name,
        "people_see_robot: false is for niar and hybrid; NAR's people respond to the robot by design",
        field="people_see_robot",
    )
    require(
        1 <= p.likelihood_passes <= horizon_steps,
        name,
        f"likelihood_passes must be in [1, horizon_steps = {horizon_steps}], got {p.likelihood_passes}",
    )
    require(
        math.isclose(step_s, LEARNED_STEP_S, abs_tol=1e-9),
        name,
        f"the models were trained on steps of {LEARNED_STEP_S} s; "
        f"the planner's step_s must be {LEARNED_STEP_S}, got {step_s}",
    )
    require(horizon_steps >= 1, name, f"horizon_steps must be >= 1, got {horizon_steps}")
    for param in ("weights", "goal_weights"):  # "" is the shipped file, whose absence the load reports
        path = getattr(p, param)
        if path and not Path(path).is_file():
            raise WeightsNotFound(
                f"{name}: {param}: no file at {path!r}; train one (`twin train`) or leave {param} out for the "
                "shipped weights",
                key_of(name, param),
            )
    # ComputeHumanGoals decodes goal_samples trajectories per person every planning step
    at_most(p, name, {"goal_samples": 10_000}, "ComputeHumanGoals decodes that many trajectories per person per step")
    return p


@dataclass(frozen=True)
class PredictorSpec:
    """What a built-in predictor needs and provides, known without building it (a test holds it
    equal to the predictor classes' own attributes)."""

    check: Any  # (name, step_s, horizon_steps, params) -> parsed parameters, raising ParameterError
    history_dt_s: float | None  # the spacing of observed history it needs (None: any)
    conditioned: bool  # predictions depend on the robot plan (best response)
    provides_log_likelihood: bool  # phi3
    provides_unconditioned: bool  # phi4
    robot_policy: bool  # has joint_mode: a policy for the robot agent (what gcbc executes)
    robot_latent: bool  # has robot_paths: the robot agent's paths from latent draws (cem's space: latent)

    def capabilities(self) -> dict[str, bool]:
        """The provides_* attributes, as critic_params takes them."""
        return {
            "provides_log_likelihood": self.provides_log_likelihood,
            "provides_unconditioned": self.provides_unconditioned,
        }


def no_params(name: str, step_s: float, horizon_steps: int, params: Mapping[str, Any]) -> None:
    """A predictor without parameters: any given one is an error."""
    if params:
        raise ParameterError(
            f"{name}: takes no parameters, got {', '.join(sorted(map(str, params)))}",
            (str(sorted(map(str, params))[0]),),
        )
    if not (math.isfinite(step_s) and step_s > 0) or horizon_steps < 1:
        raise ParameterError(f"{name}: need step_s > 0 and horizon_steps >= 1, got {step_s} and {horizon_steps}")


PREDICTORS: dict[str, PredictorSpec] = {
    "constant_velocity": PredictorSpec(no_params, None, False, False, False, False, False),
    "nar": PredictorSpec(learned_params, LEARNED_STEP_S, True, True, True, True, False),
    "niar": PredictorSpec(learned_params, LEARNED_STEP_S, False, True, False, True, True),
    "hybrid": PredictorSpec(learned_params, LEARNED_STEP_S, False, True, False, True, True),
}


def check_history_spacing(name: str, needs: float | None, history_dt_s: float | None) -> None:
    """ParameterError (at `predictor`) unless predictor `name`, which needs history `needs` s apart
    (None: any), can use the observations' spacing `history_dt_s` (None: not known)."""
    if needs is not None and history_dt_s is not None and not math.isclose(needs, history_dt_s, abs_tol=1e-6):
        raise ParameterError(
            f"predictor {name!r} needs the people's history {needs} s apart (the spacing it was "
            f"trained on); the scenario's people.history_dt_s is {history_dt_s}",
            ("predictor",),
        )


# ---- planners ----


@dataclass(frozen=True)
class PredictionParams:
    """What every planner that predicts people has (`mppi`, `cem`, `gcbc`, `dwa-pred`).

    Attributes:
        step_s: plan step, seconds (paper: 0.4, the datasets' rate); each action is held this long
            and the acceleration limits act over it.
        horizon_steps: T (paper: 12).
        predictor, predictor_params: the people predictor by name (`registry.make_predictor`).
        max_people, people_radius_m: the people planned with (paper: 5 nearest within 5 m).
        goal_min_m, goal_max_m: the goal handed to the predictor has its distance clipped to this
            range (paper: [3, 10], the range its goal-conditioned models were trained on).
        threads: torch intra-op threads while planning, restored afterwards (0: leave torch's
            setting). The batches are ~10^4 elements, where a second thread costs more than it
            gives (benchmarks/planners.py measures it).
    """

    step_s: float = 0.4
    horizon_steps: int = 12
    predictor: str = "constant_velocity"
    predictor_params: dict = field(default_factory=dict)
    max_people: int = 5
    people_radius_m: float = 5.0
    goal_min_m: float = 3.0
    goal_max_m: float = 10.0
    threads: int = 1

    def validate(self, where: str) -> None:
        """Raise ParameterError naming the first bad field (types are checked by `from_kwargs`)."""
        require(self.horizon_steps >= 1, where, f"horizon_steps must be >= 1, got {self.horizon_steps}")
        require(self.threads >= 0, where, f"threads must be >= 0, got {self.threads}")
        require(self.max_people >= 0, where, f"max_people must be >= 0, got {self.max_people}")
        for name in ("step_s", "people_radius_m", "goal_max_m"):
            require(getattr(self, name) > 0, where, f"{name} must be > 0, got {getattr(self, name)}")
        require(
            0 <= self.goal_min_m <= self.goal_max_m,
            where,
            f"need 0 <= goal_min_m <= goal_max_m, got {self.goal_min_m} and {self.goal_max_m}",
            field="goal_min_m",
        )
        at_most(
            self,
            where,
            {"horizon_steps": MAX_HORIZON_STEPS, "max_people": MAX_PEOPLE, "threads": 256},
            "a bound far beyond any use, so that a typo is an error here",
        )


@dataclass(frozen=True)
class LocalPlanParams(PredictionParams):
    """What every planner that plans with people and a sub-goal has (`mppi`, `cem`, `gcbc`): the
    `PredictionParams` (the local goal is the sub-goal clipped to [goal_min_m, goal_max_m]) and

    Attributes:
        goal_tolerance_m: closer than this to the goal, the planner brakes to a stop.
        global_plan: `GlobalPlanParams` fields.
        stuck_after_s: at rest away from the goal and commanding rest this long, the planner
            reports itself stuck (`planner.progress`).
    """

    goal_tolerance_m: float = 0.15
    global_plan: dict = field(default_factory=dict)
    stuck_after_s: float = 1.0

    def validate(self, where: str) -> None:
        """Raise ParameterError naming the first bad field (types are checked by `from_kwargs`)."""
        super().validate(where)
        require(self.goal_tolerance_m >= 0, where, f"goal_tolerance_m must be >= 0, got {self.goal_tolerance_m}")
        require(self.stuck_after_s > 0, where, f"stuck_after_s must be > 0, got {self.stuck_after_s}")
        self.global_plan_params(where)

    def global_plan_params(self, where: str) -> GlobalPlanParams:
        """The `global_plan` section, parsed."""
        return from_kwargs(GlobalPlanParams, self.global_plan, f"{where}: global_plan")


# Upper bounds: far beyond the paper's settings (12 steps, 5 people, 800 samples), low enough that
# what a planning step allocates stays well inside a machine's memory.
MAX_HORIZON_STEPS = 100
MAX_PEOPLE = 100
MAX_SAMPLES = 100_000
# per plan call a sampling planner holds several float32 tensors of samples x horizon_steps x
# (substeps + max_people) x 2 elements; 10^7 such points keep each under 100 MB
MAX_BATCH_POINTS = 10_000_000


@dataclass(frozen=True)
class SamplingParams(LocalPlanParams):
    """Settings shared by the sampling planners (SI units; defaults are the paper's where it has them):
    those of `LocalPlanParams` and

    Attributes:
        samples: N_s, plans sampled per iteration (paper: 800).
        substeps: map evaluation points per step, along the robot's chord (1: the step ends, as
            the paper). With 2, a chord of 0.28 m (0.7 m/s * 0.4 s) between two points outside
            the lethal distance (0.228 m) of an obstacle passes no closer than 0.217 m to it, with
            1 it could come to 0.18 m. (The collision term has its own `continuous` option.)
        rollout: "exact" (arcs) or "euler" (the paper's Pol2Cart(a) * dt).
        noise_v_mps, noise_w_radps: standard deviations of the Gaussian policy. The paper's
            Sigma = I is wide against the window of one 0.4 s step (+-0.2 m/s, +-1.28 rad/s):
            84 % of the v perturbations land beyond it and are clipped to its edges, the samples
            are bang-bang and the weighted mean (the command) jitters at the maximum angular
            acceleration. 0.3 m/s and 0.6 rad/s still span the window with fewer
            samples clipped to its edges.
        warm_start: start each plan from the previous one, rolled by the time elapsed.
        terminal: what the rolling operator puts at the end: "zero" (paper) or "repeat" (the last).
        max_logged_samples: at most this many sampled plans go into PlanInfo.samples_world.
        critics: per-critic parameters, name -> {weight, power, enabled, ...} (`CRITIC_PARAMS`).
        costmap: `CostmapParams` fields.
    """

    samples: int = 800
    substeps: int = 2
    rollout: str = "exact"
    noise_v_mps: float = 0.3
    noise_w_radps: float = 0.6
    warm_start: bool = True
    terminal: str = "zero"
    max_logged_samples: int = 64
    critics: dict = field(default_factory=dict)
    costmap: dict = field(default_factory=dict)

    def validate(self, where: str) -> None:
        """Raise ParameterError naming the first bad field."""
        super().validate(where)
        for name in ("samples", "substeps", "max_logged_samples"):
            require(getattr(self, name) >= 1, where, f"{name} must be >= 1, got {getattr(self, name)}")
        require(self.samples >= 2, where, f"samples must be >= 2, got {self.samples}")
        for name in ("noise_v_mps", "noise_w_radps"):
            require(getattr(self, name) > 0, where, f"{name} must be > 0, got {getattr(self, name)}")
        require(self.rollout in ("exact", "euler"), where, f"rollout must be 'exact' or 'euler', got {self.rollout!r}")
        require(
            self.terminal in ("zero", "repeat"), where, f"terminal must be 'zero' or 'repeat', got {self.terminal!r}"
        )
        at_most(
            self,
            where,
            {"samples": MAX_SAMPLES, "substeps": 20, "max_logged_samples": MAX_SAMPLES},
            "what one plan call allocates grows with it",
        )
        points = self.samples * self.horizon_steps * (self.substeps + self.max_people)
        require(
            points <= MAX_BATCH_POINTS,
            where,
            f"samples * horizon_steps * (substeps + max_people) = {points} must be at most {MAX_BATCH_POINTS} "
            f"(the points one plan call evaluates; each is several float32 values): lower samples",
            field="samples",
        )
        self.costmap_params(where)

    def costmap_params(self, where: str) -> CostmapParams:
        """The `costmap` section, parsed."""
        return from_kwargs(CostmapParams, self.costmap, f"{where}: costmap")


@dataclass(frozen=True)
class MPPIParams(SamplingParams):
    """MPPI settings: the shared ones (`SamplingParams`) plus

    Attributes:
        temperature: gamma (paper: 1); lower is greedier.
        iterations: MPPI updates per plan call (paper: 1).
    """

    temperature: float = 1.0
    iterations: int = 1

    def validate(self, where: str) -> None:
        super().validate(where)
        require(self.temperature > 0, where, f"temperature must be > 0, got {self.temperature}")
        require(self.iterations >= 1, where, f"iterations must be >= 1, got {self.iterations}")
        at_most(self, where, {"iterations": 100}, "each is a full batch evaluation per plan call")


@dataclass(frozen=True)
class CEMParams(SamplingParams):
    """CEM settings: the shared ones (`SamplingParams`; noise_* are the initial deviations) plus

    Attributes:
        iterations: refits per plan call (paper: 3).
        elite_fraction: share of the samples kept as elites, in (0, 1].
        min_noise_v_mps, min_noise_w_radps: floors of the refitted standard deviations.
        space: what the Gaussian is over. "controls": the (v, w) sequences. "latent": the robot
            agent's latent noise z (T x 2) of the predictor's NIAR (the paper's CEM-Hybrid-L), from
            N(0, I) at every call; each draw is decoded into a path toward the robot's goal and
            tracked into feasible controls (`TorchDynamics.track`). Needs a predictor with
            `robot_paths` (niar, hybrid); noise_* and warm_start do not apply.
        min_noise_latent: floor of the refitted latent standard deviations (space: latent).
    """

    iterations: int = 3
    elite_fraction: float = 0.1
    min_noise_v_mps: float = 0.02
    min_noise_w_radps: float = 0.05
    space: str = "controls"
    min_noise_latent: float = 0.05

    def validate(self, where: str) -> None:
        super().validate(where)
        require(self.iterations >= 1, where, f"iterations must be >= 1, got {self.iterations}")
        at_most(self, where, {"iterations": 100}, "each is a full batch evaluation per plan call")
        require(0 < self.elite_fraction <= 1, where, f"elite_fraction must be in (0, 1], got {self.elite_fraction}")
        for name in ("min_noise_v_mps", "min_noise_w_radps", "min_noise_latent"):
            require(getattr(self, name) >= 0, where, f"{name} must be >= 0, got {getattr(self, name)}")
        require(
            self.space in ("controls", "latent"), where, f"space must be 'controls' or 'latent', got {self.space!r}"
        )


@dataclass(frozen=True)
class GCBCParams(LocalPlanParams):
    """GCBC settings: those of `LocalPlanParams` (people, goal and global plan mean what they mean in
    `mppi`; `horizon_steps` is the length of the reported most likely path), with a learned
    predictor (`planner.learned`: nar, niar or hybrid) by default."""

    predictor: str = "nar"

    def validate(self, where: str) -> None:
        """Raise ParameterError naming the first bad field (types are checked by `from_kwargs`)."""
        super().validate(where)
        require(
            not (isinstance(self.predictor_params, dict) and self.predictor_params.get("stochastic")),
            where,
            "predictor_params.stochastic: GCBC executes the model's most likely step, it plans with no forecast",
            field="predictor_params",
        )


@dataclass(frozen=True)
class DWAParams:
    """DWA settings (all SI units). Each weight multiplies a cost term normalised to [0, 1].

    Attributes:
        n_v: samples of v across the dynamic window (>= 1; both window edges are included). The
            v window is only 2 * a_max * dt = 0.1 m/s wide at 10 Hz, so few samples suffice.
        n_w: samples of w across the dynamic window (>= 1; odd keeps the current w on the grid).
            21 over the 0.64 rad/s wide window is a 0.032 rad/s resolution.
        horizon_s: how long each (v, w) is simulated for the heading term, seconds. Longer makes
            turning away from the goal look worse, shorter sees a wall later.
        n_steps: points per time arc (the logged plans; the heading uses only the last one, and
            the integration is exact, so this is resolution only).
        heading_weight: alpha, weight of the goal-heading cost.
        clearance_weight: beta, weight of the clearance (dist) cost.
        velocity_weight: gamma, weight of the velocity cost.
        clearance_cap_m: how far along each curvature collisions are looked for, metres; free
            lengths beyond it count as fully free (Fox et al. cap dist likewise). It must exceed
            the braking distance v_max^2 / (2 a_max) = 0.49 m; 2.5 m lets the robot start turning
            well before a person, without reacting to the whole room.
        safety_margin_m: added to the robot radius when checking collisions: the twin's robot
            does not track commands perfectly, and obstacles are sampled by beams.
        person_margin_m: extra inflation of the tracked people, on top of safety_margin_m. Plain
            DWA takes people as standing still, but a walker covers ~0.14 m between two plans
            and replayed people ignore the robot, so they get a wider berth than walls.
        collision_step_m: spacing of the collision-check points along each path, metres; 5 cm
            lets an obstacle come at most about 1 mm closer between two points than at them.
        scan_cell_m: lidar points are merged into cells of this size, each a circle covering its
            cell (`thin_points`): collisions are then conservative by up to 2.8 cm at 4 cm, and a
            wall's ~800 returns shrink to a few hundred. 0 keeps the raw points.
        goal_tolerance_m: within this distance of the goal the planner brakes to a stop.
        approach_fraction: the approach profile v_des brakes at this fraction of a_max (in (0, 1];
            below 1 the window keeps room to follow the curve from a late start).
        max_logged_samples: at most this many arcs are returned in PlanInfo.samples_world.
        stuck_after_s: at rest away from the goal and choosing to stay there this long, the
            planner reports itself stuck (`planner.progress`).
    """

    n_v: int = 7
    n_w: int = 21
    horizon_s: float = 2.0
    n_steps: int = 10
    heading_weight: float = 1.0
    clearance_weight: float = 1.0
    velocity_weight: float = 0.5
    clearance_cap_m: float = 2.5
    safety_margin_m: float = 0.1
    person_margin_m: float = 0.2
    collision_step_m: float = 0.05
    scan_cell_m: float = 0.04
    goal_tolerance_m: float = 0.15
    approach_fraction: float = 0.5
    max_logged_samples: int = 64
    stuck_after_s: float = 1.0

    def validate(self, where: str) -> None:
        """Raise ParameterError naming the first bad field (`params.from_kwargs` calls it)."""
        for name in ("n_v", "n_w", "n_steps", "max_logged_samples"):
            require(getattr(self, name) >= 1, where, f"{name} must be >= 1, got {getattr(self, name)}")
        for name in ("horizon_s", "clearance_cap_m", "collision_step_m", "stuck_after_s"):
            require(getattr(self, name) > 0, where, f"{name} must be > 0, got {getattr(self, name)}")
        require(
            0 < self.approach_fraction <= 1, where, f"approach_fraction must be in (0, 1], got {self.approach_fraction}"
        )
        for name in (
            "heading_weight",
            "clearance_weight",
            "velocity_weight",
            "safety_margin_m",
            "person_margin_m",
            "goal_tolerance_m",
            "scan_cell_m",
        ):
            require(getattr(self, name) >= 0, where, f"{name} must be >= 0, got {getattr(self, name)}")
        require(
            self.heading_weight + self.clearance_weight + self.velocity_weight > 0,
            where,
            "at least one of heading_weight, clearance_weight, velocity_weight must be > 0",
            field="heading_weight",
        )
        at_most(
            self,
            where,
            {"n_v": 1000, "n_w": 1000, "n_steps": 1000, "max_logged_samples": 10_000},
            "a bound far beyond any use, so that a typo is an error here",
        )
        points = (self.n_v * self.n_w + 1) * math.ceil(self.clearance_cap_m / self.collision_step_m)
        require(
            points <= MAX_PATH_POINTS,
            where,
            f"(n_v * n_w + 1) * clearance_cap_m / collision_step_m = {points} path points must be at most "
            f"{MAX_PATH_POINTS} (each plan call measures every one against every obstacle): lower n_v or n_w, "
            f"or raise collision_step_m",
            field="collision_step_m",
        )


# Path points per plan call (samples x points per path): the distance matrix to the obstacles is
# points x obstacles float32, so 2e5 points against a wall's few hundred cells stay under 1 GB.
MAX_PATH_POINTS = 200_000


@dataclass(frozen=True)
class DWAPredParams(PredictionParams, DWAParams):
    """`DWAParams` plus the prediction settings every predicting planner has (`PredictionParams`:
    predictor, people, prediction grid, goal clip, threads; the goal handed to the predictor is the
    final goal clipped to [goal_min_m, goal_max_m]) and

    Attributes:
        people_clearance_m: lidar returns within person radius + this of a planned person are
            that person (as `CostmapParams.people_clearance_m`).
    """

    people_clearance_m: float = 0.15

    def validate(self, where: str) -> None:
        """Raise ParameterError naming the first bad field (`params.from_kwargs` calls it)."""
        DWAParams.validate(self, where)
        PredictionParams.validate(self, where)
        require(self.people_clearance_m >= 0, where, f"people_clearance_m must be >= 0, got {self.people_clearance_m}")


def latent_needs_paths(name: str, predictor: str) -> str:
    """The message for a cem in latent space whose predictor cannot decode robot paths."""
    return (
        f"{name}: space 'latent' needs a predictor that decodes the robot's paths from latent noise "
        f"(robot_paths); {predictor!r} has none: use niar or hybrid"
    )


def gcbc_needs_policy(name: str, predictor: str) -> str:
    """The message for a gcbc whose predictor has no policy for the robot."""
    return (
        f"{name}: predictor {predictor!r} has no policy for the robot (joint_mode); "
        f"use a learned one: nar, niar or hybrid"
    )


@dataclass(frozen=True)
class ConstantParams:
    """`constant`: the command (v_mps, w_radps) in the robot frame, sent at every step."""

    v_mps: float = 0.0
    w_radps: float = 0.0


@dataclass(frozen=True)
class PolicyParams:
    """A trained RL policy (`planner.policy`): `weights`, a `planner.models.policy` file (the presets name
    the shipped ones). What the policy reads and how long it holds an action are the file's; whether they
    fit the scenario (its control period and history spacing) is checked when the planner is built,
    as a learned predictor's weights are, so `twin check` (torch-free) does not see it."""

    weights: str = ""

    def validate(self, where: str) -> None:
        """Raise ParameterError naming the first bad field (types are checked by `from_kwargs`)."""
        require(bool(self.weights), where, "weights: name a policy file (`twin train td3|td3-bc|cql`)", field="weights")
        if not Path(self.weights).is_file():
            raise WeightsNotFound(
                f"{where}: weights: no file at {self.weights!r}; train one (`twin train td3|td3-bc|cql`)",
                key_of(where, "weights"),
            )


# the built-in planners' parameter classes by registered name
PLANNER_PARAMS: dict[str, type] = {
    "constant": ConstantParams,
    "dwa": DWAParams,
    "dwa-pred": DWAPredParams,
    "mppi": MPPIParams,
    "cem": CEMParams,
    "gcbc": GCBCParams,
    "policy": PolicyParams,
}

# ---- presets: the paper's learned planners ----

_ON = {"enabled": True}
# phi4's weight for the best-response (NAR) presets; the paper gives none. At critics' default of 1
# the social term is small against tens of nats of phi3, so the robot expects people to yield.
_SOCIAL = {"enabled": True, "weight": 10.0}
# the goal critic's weight for the NAR presets: NAR's density of the robot's plan favours a robot
# that keeps standing or slowing down (its past is its own motion so far), which at weight
# 1 can outweigh reaching the goal.
_GOAL = {"weight": 3.0}
_NAR_CRITICS = {"imitation": _ON, "social": _SOCIAL, "goal": _GOAL}

# name -> (the planner it presets, its preset parameters)
# the shipped NIAR that reads the tracked velocity (planner/weights/README.md), by absolute path so that a
# preset naming it works from any directory
VELOCITY_NIAR_WEIGHTS = str(Path(__file__).resolve().parent / "weights" / "niar_v.pt")

# the shipped RL baselines (planner/weights/README.md), by absolute path as VELOCITY_NIAR_WEIGHTS
POLICY_ALGORITHMS = ("td3", "td3-bc", "cql")
POLICY_WEIGHTS = {n: str(Path(__file__).resolve().parent / "weights" / f"{n}.pt") for n in POLICY_ALGORITHMS}

PRESETS: dict[str, tuple[str, dict[str, Any]]] = {
    # the paper's RL baselines, trained in the twin (twin.rl)
    **{name: ("policy", {"weights": path}) for name, path in POLICY_WEIGHTS.items()},
    "mppi-nar": ("mppi", {"predictor": "nar", "critics": _NAR_CRITICS}),
    "mppi-niar": ("mppi", {"predictor": "niar", "critics": {"imitation": _ON}}),
    # the paper's ablations (Table 1 b): no social-influence reward; stochastic forecasts
    "mppi-nar-nsi": ("mppi", {"predictor": "nar", "critics": {**_NAR_CRITICS, "social": {"enabled": False}}}),
    "mppi-nar-st": ("mppi", {"predictor": "nar", "predictor_params": {"stochastic": True}, "critics": _NAR_CRITICS}),
    "cem-nar": ("cem", {"predictor": "nar", "critics": _NAR_CRITICS}),
    "cem-niar": ("cem", {"predictor": "niar", "critics": {"imitation": _ON}}),
    # goal weight 3 as the NAR presets, for the same NAR density of the plan (tuning log c10, t5; c11, t6)
    "cem-hybrid": ("cem", {"predictor": "hybrid", "critics": {"imitation": _ON, "goal": _GOAL}}),
    "cem-hybrid-st": (
        "cem",
        {"predictor": "hybrid", "predictor_params": {"stochastic": True}, "critics": {"imitation": _ON, "goal": _GOAL}},
    ),
    # CEM over the hybrid model's latent space (the paper's CEM-Hybrid-L)
    "cem-hybrid-l": ("cem", {"predictor": "hybrid", "space": "latent", "critics": {"imitation": _ON}}),
    "dwa-nar": ("dwa-pred", {"predictor": "nar"}),
    "gcbc-nar": ("gcbc", {"predictor": "nar"}),
    "gcbc-niar": ("gcbc", {"predictor": "niar"}),
    # the twin's own, chosen on the dense tuning windows and run once on the test (benchmarks/tuning/
    # README.md, c8, c9, t4): more people planned with than the paper's 5 nearest, and for NIAR the
    # model that reads the tracked velocity, without phi3
    "mppi-tuned": ("mppi", {"max_people": 20}),
    "mppi-niar-tuned": (
        "mppi",
        {
            "predictor": "niar",
            "max_people": 10,
            "predictor_params": {"weights": VELOCITY_NIAR_WEIGHTS},
            "critics": {"imitation": {"enabled": False}},
        },
    ),
}


def merge(preset: Mapping[str, Any], given: Mapping[str, Any]) -> dict[str, Any]:
    """`given` over `preset`, recursively where both hold a mapping (neither is modified)."""
    out = dict(preset)
    for key, value in given.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = value
    return out


def builtin_names() -> list[str]:
    """The built-in planners and presets, sorted."""
    return sorted([*PLANNER_PARAMS, *PRESETS])


def check(name: str, params: Mapping[str, Any], history_dt_s: float | None) -> Any:
    """Build built-in planner `name`'s parameter objects from `params` (a preset's merged in): every
    section, the predictor's parameters and capabilities, and the history spacing it needs against
    the observations' `history_dt_s` (None: not known). Returns the parsed parameters; raises
    ParameterError with its key, KeyError for a name that is not built in."""
    base, preset = PRESETS.get(name, (name, {}))
    if base not in PLANNER_PARAMS:
        raise KeyError(f"{name!r} is not a built-in planner")
    p = from_kwargs(PLANNER_PARAMS[base], merge(preset, params), name)
    if isinstance(p, PredictionParams):
        spec = PREDICTORS.get(p.predictor)
        if spec is None:  # not built in: registered elsewhere (checked when the planner is built) or unknown
            from planner.registry import PREDICTORS as REGISTERED

            try:
                REGISTERED.get(p.predictor)
            except KeyError as e:
                raise ParameterError(e.args[0], ("predictor",), unknown_name=True) from None
            return p
        try:
            spec.check(p.predictor, p.step_s, p.horizon_steps, p.predictor_params)
        except ParameterError as e:
            e.key = ("predictor_params", *e.key)
            raise
        check_history_spacing(p.predictor, spec.history_dt_s, history_dt_s)
        if isinstance(p, SamplingParams):
            critic_params(p.critics, spec.capabilities(), name)
        if isinstance(p, GCBCParams) and not spec.robot_policy:
            raise ParameterError(gcbc_needs_policy(name, p.predictor), ("predictor",))
        if isinstance(p, CEMParams) and p.space == "latent" and not spec.robot_latent:
            raise ParameterError(latent_needs_paths(name, p.predictor), ("predictor",))
    return p
