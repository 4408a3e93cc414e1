"""The learning agent's state: what `twin.gym` observes and what the RL planners (`planner.policy`) read,
from one `Observation`, so that a policy trained in the environment sees in the twin what it saw there.

`state` is the paper's RL state (the authors' social_nav_env.py in GitHub Mirorrn/Navigating-the-Human-Maze:
the robot's and the 5 nearest people's observed histories relative to the robot, with masks, its velocity
and the goal), in the robot frame (x forward, y left), metres, unscaled:

- `robot` (4,): v, w measured, the goal (x, y);
- `robot_history` (T, 2), `robot_history_mask` (T,): the robot's own past positions (index -1 now), zero
  where unknown;
- `people` (N, T, 2), `people_mask` (N, T): the N nearest people tracked now within `radius_m`,
  nearest first (ties by the observation's order), their observed histories, zero where unknown or where
  fewer than N are near.

`flat` lays a state out as one float32 vector for a network, in a fixed order (`KEYS`), positions divided
by `POSITION_SCALE_M` so that every input is of order 1; `mirrored` is the state of the scene reflected in
the robot's x axis (a data augmentation of the trainers: y, w and the turn command change sign).

numpy only: a shared leaf of both sides (ARCHITECTURE.md, Boundaries).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from planner.api import Observation

KEYS = ("robot", "robot_history", "robot_history_mask", "people", "people_mask")
POSITION_SCALE_M = 5.0  # the tracking radius of the paper's state: people's positions mostly within +-1


def _last(a: np.ndarray | None, t: int, axis: int) -> np.ndarray | None:
    """The last `t` entries of `a` along `axis`, zero-padded in front where it has fewer."""
    if a is None:
        return None
    n = a.shape[axis]
    if n >= t:
        return np.take(a, np.arange(n - t, n), axis=axis)
    pad = [(0, 0)] * a.ndim
    pad[axis] = (t - n, 0)
    return np.pad(a, pad)


def state(
    obs: Observation, people: int = 5, radius_m: float = 5.0, history_steps: int | None = None
) -> dict[str, np.ndarray]:
    """The agent's state at `obs` (float32 arrays, masks int8). T = `history_steps` (default: the
    observation's): a longer history is trimmed to its last T samples, a shorter one padded in front with
    unknown (zero, masked) samples, as the learned predictors take other lengths."""
    if history_steps is not None and history_steps != obs.people_valid.shape[1]:
        obs = dataclasses.replace(
            obs,
            people_xy_world=_last(obs.people_xy_world, history_steps, 1),
            people_vel_world=_last(obs.people_vel_world, history_steps, 1),
            people_valid=_last(obs.people_valid, history_steps, 1),
            robot_xy_history_world=_last(obs.robot_xy_history_world, history_steps, 0),
            robot_history_valid=_last(obs.robot_history_valid, history_steps, 0),
        )
    t = obs.people_valid.shape[1]
    goal = obs.to_robot_frame(obs.goal_world)
    out: dict[str, np.ndarray] = {
        "robot": np.array([obs.velocity[0], obs.velocity[1], goal[0], goal[1]], dtype=np.float32)
    }
    if obs.robot_xy_history_world is not None:
        mask = obs.robot_history_valid.astype(np.int8)
        out["robot_history"] = (obs.to_robot_frame(obs.robot_xy_history_world) * mask[:, None]).astype(np.float32)
        out["robot_history_mask"] = mask
    else:
        out["robot_history"], out["robot_history_mask"] = np.zeros((t, 2), np.float32), np.zeros(t, np.int8)
    xy, mask = np.zeros((people, t, 2), np.float32), np.zeros((people, t), np.int8)
    now = obs.people_valid[:, -1]
    d = np.where(now, np.linalg.norm(obs.people_xy_world[:, -1] - obs.pose_world[:2], axis=1), np.inf)
    nearest = np.argsort(d, kind="stable")[:people]
    chosen = nearest[d[nearest] <= radius_m]
    valid = obs.people_valid[chosen]
    xy[: len(chosen)] = obs.to_robot_frame(obs.people_xy_world[chosen]) * valid[:, :, None]
    mask[: len(chosen)] = valid
    out["people"], out["people_mask"] = xy, mask
    return out


def flat_size(people: int, history_steps: int) -> int:
    """Length of `flat`'s vector."""
    return 4 + 3 * history_steps + 3 * people * history_steps


def flat(s: dict[str, np.ndarray]) -> np.ndarray:
    """One float32 vector: `KEYS` in order, each flattened; positions / POSITION_SCALE_M, masks 0/1,
    v and w as they are. Accepts a batch (leading axes) as well."""
    robot = np.asarray(s["robot"], dtype=np.float32)
    lead = robot.shape[:-1]
    parts = [
        np.concatenate([robot[..., :2], robot[..., 2:] / POSITION_SCALE_M], axis=-1),
        np.asarray(s["robot_history"], np.float32).reshape(*lead, -1) / POSITION_SCALE_M,
        np.asarray(s["robot_history_mask"], np.float32).reshape(*lead, -1),
        np.asarray(s["people"], np.float32).reshape(*lead, -1) / POSITION_SCALE_M,
        np.asarray(s["people_mask"], np.float32).reshape(*lead, -1),
    ]
    return np.concatenate(parts, axis=-1).astype(np.float32)


def mirrored(s: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The state of the scene reflected in the robot's x axis: every y and the turn rate w negated."""
    out = {k: np.array(v, copy=True) for k, v in s.items()}
    out["robot"][..., 1] *= -1  # w
    out["robot"][..., 3] *= -1  # goal y
    out["robot_history"][..., 1] *= -1
    out["people"][..., 1] *= -1
    return out
