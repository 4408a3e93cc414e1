"""A tiny world for planner tests without MuJoCo: wall segments, people at constant velocity.

The robot follows its commands exactly (unicycle integrated along arcs at the 0.1 s control
period; obs.velocity is the last command). Observations are built as the twin builds them: an
800-beam lidar from the robot centre ray-cast against the walls and the people's circles, and the
people's history, 8 samples 0.4 s apart ending now.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from planner.api import Observation, OccupancyGrid, PlannerContext, RobotLimits
from planner.dynamics import unicycle_rollout
from planner.registry import make

LIMITS = RobotLimits()
DT = 0.1
CONTEXT = PlannerContext(limits=LIMITS, control_period_s=DT)
ROBOT_R = 0.178
PERSON_R = 0.2
BEAMS = np.linspace(-math.pi, math.pi, 800, endpoint=False)
HISTORY = 8
HISTORY_DT = 0.4

Segment = tuple[tuple[float, float], tuple[float, float]]


@dataclass(frozen=True)
class Walker:
    """A person at `start` (x, y) at t = 0 walking with `velocity` (vx, vy) m/s."""

    start: tuple[float, float]
    velocity: tuple[float, float] = (0.0, 0.0)

    def at(self, t_s: float) -> np.ndarray:
        return np.asarray(self.start, float) + np.asarray(self.velocity, float) * t_s


def raycast(pose: np.ndarray, segments: list[Segment], circles: np.ndarray) -> np.ndarray:
    """(800,) ranges from the robot centre to the first segment or circle of PERSON_R (+inf: none)."""
    origin = pose[:2]
    d = np.stack([np.cos(BEAMS + pose[2]), np.sin(BEAMS + pose[2])], axis=-1)
    best = np.full(len(BEAMS), np.inf)
    for p, q in segments:
        p, e = np.asarray(p, float), np.asarray(q, float) - np.asarray(p, float)
        rel = p - origin
        den = d[:, 1] * e[0] - d[:, 0] * e[1]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (rel[1] * e[0] - rel[0] * e[1]) / den
            u = (rel[1] * d[:, 0] - rel[0] * d[:, 1]) / den
        hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
        best = np.where(hit & (t < best), t, best)
    for c in circles:
        f = origin - c
        b = d @ f
        disc = b * b - (f @ f - PERSON_R**2)
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        hit = (disc >= 0) & (t > 0)
        best = np.where(hit & (t < best), t, best)
    best[best > 12.0] = np.inf
    return best


def make_obs(
    pose, velocity, goal, segments=(), walkers=(), t_s: float = 0.0, static_map: OccupancyGrid | None = None
) -> Observation:
    """The observation at time t_s (people seen since t = 0; earlier history is invalid padding)."""
    h = len(walkers)
    times = t_s - HISTORY_DT * np.arange(HISTORY - 1, -1, -1)
    valid = np.broadcast_to(times >= -1e-9, (h, HISTORY)).copy()
    xy = np.array([[w.at(t) for t in times] for w in walkers]).reshape(h, HISTORY, 2)
    vel = np.array([[w.velocity for _ in times] for w in walkers], dtype=float).reshape(h, HISTORY, 2)
    xy = np.where(valid[..., None], xy, 0.0)
    vel = np.where(valid[..., None], vel, 0.0)
    now = xy[:, -1] if h else np.zeros((0, 2))
    return Observation(
        t_s=t_s,
        pose_world=np.array(pose, float),
        velocity=np.array(velocity, float),
        goal_world=np.array(goal, float),
        scan_ranges_m=raycast(np.asarray(pose, float), list(segments), now),
        scan_angles_rad=BEAMS.copy(),
        scan_origin_robot=np.zeros(2),
        scan_range_min_m=0.15,
        scan_range_max_m=12.0,
        people_ids=np.arange(h, dtype=np.int64),
        people_xy_world=xy,
        people_vel_world=vel,
        people_valid=valid,
        history_dt_s=HISTORY_DT,
        person_radius_m=PERSON_R,
        robot_radius_m=ROBOT_R,
        static_map=static_map,
    )


@dataclass
class Run:
    poses: np.ndarray  # (S + 1, 3)
    commands: np.ndarray  # (S, 2)
    people: np.ndarray  # (S + 1, H, 2)
    infos: list = field(default_factory=list)

    def min_person_distance(self) -> float:
        if self.people.shape[1] == 0:
            return math.inf
        return float(np.min(np.linalg.norm(self.people - self.poses[:, None, :2], axis=-1)))


def drive(
    planner_name: str,
    goal,
    segments=(),
    walkers=(),
    steps: int = 200,
    start=(0.0, 0.0, 0.0),
    velocity=(0.0, 0.0),
    static_map: OccupancyGrid | None = None,
    stop_within: float | None = None,
    keep_infos: bool = False,
    seed: int = 0,
    **params,
) -> Run:
    """Close the loop for `steps` control periods (or until within `stop_within` of the goal)."""
    planner = make(planner_name, CONTEXT, **params)
    planner.reset(seed)
    pose, vel = np.array(start, float), np.array(velocity, float)
    poses, commands, people, infos = [pose], [], [], []
    for i in range(steps):
        t = i * DT
        people.append(np.array([w.at(t) for w in walkers]).reshape(len(walkers), 2))
        cmd, info = planner.plan(make_obs(pose, vel, goal, segments, walkers, t, static_map))
        if keep_infos:
            infos.append(info)
        vel = np.array([cmd.v_mps, cmd.w_radps])
        pose = unicycle_rollout(pose, vel[None, None], DT)[0, -1]
        poses.append(pose)
        commands.append(vel)
        if stop_within is not None and np.hypot(*(pose[:2] - np.asarray(goal))) <= stop_within:
            break
    people.append(np.array([w.at(len(commands) * DT) for w in walkers]).reshape(len(walkers), 2))
    return Run(np.array(poses), np.array(commands), np.array(people), infos)


def wall_grid(
    segments: list[Segment], resolution_m: float = 0.05, margin_m: float = 3.0, thickness_m: float = 0.1
) -> OccupancyGrid:
    """An occupancy grid of the wall segments (cells within thickness/2 of a segment)."""
    pts = np.array([p for seg in segments for p in seg], float)
    lo, hi = pts.min(0) - margin_m, pts.max(0) + margin_m
    cols, rows = np.ceil((hi - lo) / resolution_m).astype(int)
    cx = lo[0] + (np.arange(cols) + 0.5) * resolution_m
    cy = lo[1] + (np.arange(rows) + 0.5) * resolution_m
    gx, gy = np.meshgrid(cx, cy)
    occ = np.zeros((rows, cols), bool)
    for p, q in segments:
        p, q = np.asarray(p, float), np.asarray(q, float)
        e = q - p
        t = np.clip(((gx - p[0]) * e[0] + (gy - p[1]) * e[1]) / (e @ e), 0, 1)
        d = np.hypot(gx - p[0] - t * e[0], gy - p[1] - t * e[1])
        occ |= d <= thickness_m / 2 + resolution_m / 2
    return OccupancyGrid(lo, resolution_m, occ)


class StandInPredictor:
    """What the tests' stand-in predictors share: no capabilities, any history spacing, the horizon."""

    history_dt_s = None
    conditioned = False
    provides_log_likelihood = False
    provides_unconditioned = False

    def __init__(self, step_s: float, horizon_steps: int, **params: object) -> None:
        self.horizon = horizon_steps
