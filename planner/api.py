"""The planner's side of the boundary: what a planner sees and what it returns (`planner.registry`
finds planners by name).

The twin builds an `Observation` (only `twin.observe` does), calls `Planner.plan`, and applies the
returned `Command`. Nothing here knows about MuJoCo: observations are plain numpy arrays, so every
planner can be tested, benchmarked and replayed without a simulator.

Frames: arrays named `*_world` are in the z-up world frame (x, y in metres, yaw in radians,
counter-clockwise from +x). The robot frame has x forward and y left; `Observation.to_robot_frame`
converts. Shapes are batch-first: H people, T history samples (oldest first), R lidar beams.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np


@dataclass(frozen=True)
class RobotLimits:
    """Velocity and acceleration limits of a differential-drive base.

    Defaults are the paper's LoCoBot limits (Interbotix navigation settings): 0.7 m/s, 1.0 rad/s,
    0.5 m/s^2, 3.2 rad/s^2. `v_min_mps` is 0: the robot does not drive backwards into a crowd it
    cannot see behind it (the lidar does, but the paper's planners never reverse).
    """

    v_min_mps: float = 0.0
    v_max_mps: float = 0.7
    w_max_radps: float = 1.0
    a_max_mps2: float = 0.5
    alpha_max_radps2: float = 3.2

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not math.isfinite(value):
                raise ValueError(f"RobotLimits.{f.name} must be finite, got {value}")
        if not self.v_min_mps <= 0.0 < self.v_max_mps:
            raise ValueError(
                f"RobotLimits: need v_min_mps <= 0 < v_max_mps (the robot must be able to stop), "
                f"got {self.v_min_mps} and {self.v_max_mps}"
            )
        for name in ("v_max_mps", "w_max_radps", "a_max_mps2", "alpha_max_radps2"):
            if getattr(self, name) <= 0:
                raise ValueError(f"RobotLimits.{name} must be > 0, got {getattr(self, name)}")


# The widest limits a LoCoBot scenario may set: the Kobuki base's maxima (0.7 m/s either way, 3.14 rad/s);
# the acceleration bounds only catch typos, far above what the wheels can transmit.
LOCOBOT_MAX_LIMITS = RobotLimits(
    v_min_mps=-0.7, v_max_mps=0.7, w_max_radps=3.14, a_max_mps2=10.0, alpha_max_radps2=50.0
)


@dataclass(frozen=True)
class OccupancyGrid:
    """A static occupancy grid in the world frame (row = y, column = x).

    `occupied[r, c]` is True where cell (r, c) holds an obstacle; the cell's lower-left corner is
    `origin_xy + (c, r) * resolution_m`.
    """

    origin_xy: np.ndarray  # (2,) metres
    resolution_m: float
    occupied: np.ndarray  # (rows, cols) bool


@dataclass(frozen=True)
class Observation:
    """Everything a planner may know at one control step.

    People are those tracked at time `t_s` (within the twin's tracking range). Their history holds
    T samples spaced `history_dt_s` apart ending at `t_s` (index -1 is now); samples from before a
    person was tracked are zero and marked False in `people_valid`, as the paper pads short
    histories with zeros.

    The robot's own past positions lie on the same T instants (`robot_xy_history_world`, index -1 is
    now): the twin records them from odometry and, at a takeover, seeds the time before the start
    with the replaced person's observed positions. Unknown samples (before the start without a seed)
    are zero and False in `robot_history_valid`; both are None where the builder knows no history.
    """

    t_s: float
    pose_world: np.ndarray  # (3,) x_m, y_m, yaw_rad
    velocity: np.ndarray  # (2,) v_mps, w_radps measured in the robot frame
    goal_world: np.ndarray  # (2,) x_m, y_m
    scan_ranges_m: np.ndarray  # (R,) +inf where there was no return
    scan_angles_rad: np.ndarray  # (R,) beam directions in the robot frame
    scan_origin_robot: np.ndarray  # (2,) where the beams start, in the robot frame (the lidar)
    scan_range_min_m: float
    scan_range_max_m: float
    people_ids: np.ndarray  # (H,) int64, stable for the episode
    people_xy_world: np.ndarray  # (H, T, 2)
    people_vel_world: np.ndarray  # (H, T, 2) m/s
    people_valid: np.ndarray  # (H, T) bool
    history_dt_s: float
    person_radius_m: float
    robot_radius_m: float
    static_map: OccupancyGrid | None = None  # the static obstacles (twin.staticmap); None: no map known
    robot_xy_history_world: np.ndarray | None = None  # (T, 2) the robot's past positions; None: unknown
    robot_history_valid: np.ndarray | None = None  # (T,) bool, with robot_xy_history_world

    def to_robot_frame(self, xy_world: np.ndarray) -> np.ndarray:
        """Express world points (..., 2) in the robot frame (x forward, y left)."""
        x, y, yaw = self.pose_world
        c, s = math.cos(yaw), math.sin(yaw)
        d = np.asarray(xy_world, dtype=float) - np.array([x, y])
        return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], axis=-1)

    def scan_points_robot(self) -> np.ndarray:
        """Lidar returns as points (M, 2) in the robot frame; beams without a return are dropped."""
        hit = np.isfinite(self.scan_ranges_m)
        r = self.scan_ranges_m[hit]
        a = self.scan_angles_rad[hit]
        return self.scan_origin_robot + np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)


@dataclass(frozen=True)
class Command:
    """A velocity command in the robot frame."""

    v_mps: float
    w_radps: float


@dataclass
class PlanInfo:
    """What a planner may report about how it chose its command (for logs, videos and tuning).

    `cost_terms` maps a term name to its value for the chosen command; totals are their sums.
    Trajectories are in the world frame: K samples, T' planning steps, (x, y, yaw) each.
    `status` says whether the planner can make progress; "stuck" comes with a `reason` (e.g. no
    admissible velocity, or at rest away from the goal with staying put the best choice).
    """

    cost_terms: dict[str, float] = field(default_factory=dict)
    plan_world: np.ndarray | None = None  # (T', 3) the chosen plan
    samples_world: np.ndarray | None = None  # (K, T', 3) a subset of evaluated trajectories
    sample_weights: np.ndarray | None = None  # (K,)
    predictions_world: np.ndarray | None = None  # (H, T', 2) predicted people positions
    prediction_ids: np.ndarray | None = None  # (H,) ids matching Observation.people_ids
    prediction_dt_s: float | None = None  # predictions_world[:, k] is the forecast for k + 1 such steps ahead
    diagnostics: dict[str, float] = field(default_factory=dict)  # not costs: e.g. admissible sample count
    status: str = "ok"  # STATUS_OK, or STATUS_STUCK: the planner cannot make progress toward the goal
    reason: str = ""  # why, in words, when status is not "ok"


STATUS_OK = "ok"
STATUS_STUCK = "stuck"


@runtime_checkable
class Planner(Protocol):
    """A local planner: one observation in, one command out, at the control rate."""

    name: str

    def reset(self, seed: int) -> None:
        """Start an episode: forget warm starts and create this planner's generators from `seed`."""

    def plan(self, obs: Observation) -> tuple[Command, PlanInfo]:
        """Choose the next command. Must not modify `obs`."""


@dataclass(frozen=True)
class PlannerContext:
    """What every planner is built with: the robot it drives, the rate it runs at, and the spacing of
    the observations' people history (`Observation.history_dt_s`; None: not known, so not checked)."""

    limits: RobotLimits
    control_period_s: float
    history_dt_s: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.control_period_s) and self.control_period_s > 0):
            raise ValueError(f"PlannerContext.control_period_s must be finite and > 0, got {self.control_period_s}")
        if self.history_dt_s is not None and not (math.isfinite(self.history_dt_s) and self.history_dt_s > 0):
            raise ValueError(f"PlannerContext.history_dt_s must be finite and > 0, got {self.history_dt_s}")


class ParameterError(ValueError):
    """A planner's parameters are wrong (unknown name, bad value); raised by factories and `make`.

    `key` is the offending parameter's path inside the planner's parameters, e.g. ("samples",) or
    ("critics", "social", "weight"); () where no single key is at fault. The twin reports the error
    at `planner.params.<key>`. `unknown_name`: the error is an unknown registered name.
    """

    def __init__(self, message: str, key: tuple[str, ...] = (), unknown_name: bool = False) -> None:
        super().__init__(message)
        self.key = tuple(str(k) for k in key)
        self.unknown_name = unknown_name
