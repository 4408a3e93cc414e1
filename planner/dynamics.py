"""Differential-drive (unicycle) kinematics and the dynamic window, batched in numpy.

Shared by the sampling planners (DWA in numpy; MPPI and CEM through
`planner.torch_dynamics.TorchDynamics`, the same functions on torch tensors, kept apart so that DWA
does not import torch), so everything here is batch-first and knows nothing about observations or
costs:

- K: number of samples (trajectories), T: number of time steps.
- A state is (x_m, y_m, yaw_rad); an action (a velocity command) is (v_mps, w_radps).
- `unicycle_rollout` integrates T piecewise-constant actions per sample, exactly along arcs.
- `dynamic_window` / `dynamic_window_clip` are the paper's DynamicWindowClipping (Algorithm 1 of
  Moder et al., after Fox et al. 1997): the velocities reachable within one period `dt` from the
  current velocity under the acceleration limits, intersected with the velocity bounds.
- `clip_sequence` applies that clipping step by step along a sequence of actions, each step's
  window centred on the previous (clipped) action, as MPPI's inner loop does.

Shapes are checked at the boundary of every public function and a wrong shape raises ValueError
naming the argument, the expected and the received shape, because silent numpy broadcasting of a
(K, 2) against a (K, T, 2) array is the classic way to get a plausible-looking wrong result.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

from planner.api import RobotLimits

STATE_DIM = 3  # x_m, y_m, yaw_rad
ACTION_DIM = 2  # v_mps, w_radps

RolloutMethod = Literal["exact", "euler"]


def wrap_angle(angle_rad: np.ndarray | float) -> np.ndarray:
    """Wrap angles (any shape, radians) into [-pi, pi)."""
    return (np.asarray(angle_rad, dtype=float) + math.pi) % (2.0 * math.pi) - math.pi


def check_dt(dt: float, name: str = "dt") -> float:
    dt = float(dt)
    if not math.isfinite(dt) or dt <= 0.0:
        raise ValueError(f"{name} must be a finite time step > 0 s, got {dt}")
    return dt


def _check_last_dim(array: np.ndarray, size: int, name: str, what: str) -> None:
    if array.ndim == 0 or array.shape[-1] != size:
        raise ValueError(f"{name} must have shape (..., {size}) ({what}), got shape {array.shape}")


def unicycle_rollout(
    state0: np.ndarray,
    actions: np.ndarray,
    dt: float,
    method: RolloutMethod = "exact",
) -> np.ndarray:
    """Integrate a unicycle under piecewise-constant velocity commands.

    Args:
        state0: (3,) or (K, 3) start state(s) x_m, y_m, yaw_rad; a (3,) start is shared by all K.
        actions: (K, T, 2) commands (v_mps, w_radps), each held for `dt` seconds.
        dt: step length in seconds (> 0).
        method: "exact" integrates each step along its circular arc (exact for constant v, w:
            the chord has length v*dt*sinc(w*dt/2) and points along the mid-step heading, which is
            also well defined for w = 0); "euler" moves along the start-of-step heading by v*dt
            (the paper's Pol2Cart(a)*dt update; cheaper to reason about, wrong by O(w*dt)).

    Returns:
        (K, T, 3) the states after steps 1..T (the start state is not repeated). Yaw is
        accumulated, not wrapped, so that heading changes stay continuous along a trajectory.

    No Python loop over K or T: headings are a cumulative sum of w*dt, positions a cumulative sum
    of per-step displacements.
    """
    dt = check_dt(dt)
    actions = np.asarray(actions, dtype=float)
    state0 = np.asarray(state0, dtype=float)
    if actions.ndim != 3 or actions.shape[-1] != ACTION_DIM:
        raise ValueError(f"actions must have shape (K, T, 2) (v_mps, w_radps), got shape {actions.shape}")
    k = actions.shape[0]
    if state0.shape == (STATE_DIM,):
        state0 = np.broadcast_to(state0, (k, STATE_DIM))
    elif state0.shape != (k, STATE_DIM):
        raise ValueError(
            f"state0 must have shape (3,) or (K, 3) = ({k}, 3) to match actions {actions.shape}, got {state0.shape}"
        )
    if method not in ("exact", "euler"):
        raise ValueError(f"method must be 'exact' or 'euler', got {method!r}")

    v = actions[..., 0]  # (K, T)
    dyaw = actions[..., 1] * dt  # (K, T) heading change of each step
    yaw_end = state0[:, 2:3] + np.cumsum(dyaw, axis=1)  # (K, T) heading after each step
    yaw_start = yaw_end - dyaw  # (K, T) heading at the start of each step
    if method == "exact":
        # Chord of an arc of angle dyaw and length v*dt: length v*dt*sin(dyaw/2)/(dyaw/2), along the
        # mid-step heading. np.sinc(x) = sin(pi x)/(pi x), hence the 1/pi.
        step = v * dt * np.sinc(dyaw / (2.0 * math.pi))
        direction = yaw_start + 0.5 * dyaw
    else:
        step = v * dt
        direction = yaw_start
    x = state0[:, 0:1] + np.cumsum(step * np.cos(direction), axis=1)
    y = state0[:, 1:2] + np.cumsum(step * np.sin(direction), axis=1)
    return np.stack([x, y, yaw_end], axis=-1)


def dynamic_window(
    current: np.ndarray,
    limits: RobotLimits,
    dt: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The dynamic window: velocities reachable within `dt` that also respect the velocity bounds.

    Args:
        current: (..., 2) current (v_mps, w_radps).
        limits: velocity bounds [v_min, v_max] x [-w_max, w_max] and accelerations a_max, alpha_max.
        dt: the period over which the accelerations act, seconds (one control period).

    Returns:
        (lo, hi), each (..., 2): the window [v_lo, v_hi] x [w_lo, w_hi], with lo <= hi.

    The reachable interval [c - a*dt, c + a*dt] is intersected with the bounds. If the measured
    velocity lies so far outside the bounds that the intersection is empty (a person pushed the
    robot, a physics transient), the window collapses onto the nearest bound: a command outside
    the velocity bounds is never valid, while the acceleration then actually reached is up to the
    motors, not to the command.
    """
    dt = check_dt(dt)
    current = np.asarray(current, dtype=float)
    _check_last_dim(current, ACTION_DIM, "current", "v_mps, w_radps")
    bound_lo = np.array([limits.v_min_mps, -limits.w_max_radps])
    bound_hi = np.array([limits.v_max_mps, limits.w_max_radps])
    reach = np.array([limits.a_max_mps2, limits.alpha_max_radps2]) * dt
    lo = np.clip(current - reach, bound_lo, bound_hi)
    hi = np.clip(current + reach, bound_lo, bound_hi)
    # Both ends are clipped into the bounds, so an empty intersection shows up as lo == hi == the
    # nearest bound (e.g. c - reach > v_max gives lo = hi = v_max); lo <= hi always holds.
    return lo, hi


def dynamic_window_clip(
    action: np.ndarray,
    current: np.ndarray,
    limits: RobotLimits,
    dt: float,
) -> np.ndarray:
    """DynamicWindowClipping: clip requested actions into the dynamic window of `current`.

    Args:
        action: (..., 2) requested (v_mps, w_radps).
        current: (..., 2) current (v_mps, w_radps), broadcastable against `action`
            (e.g. action (K, 2) with current (2,) or (K, 2)).
        limits: the robot's velocity and acceleration limits.
        dt: one control period, seconds.

    Returns:
        (broadcast shape, 2) the clipped actions.

    Example: current (0.2, 0), request (0.7, 1.0), dt 0.1 s, a_max 0.5, alpha_max 3.2 gives
    (0.25, 0.32).
    """
    action = np.asarray(action, dtype=float)
    _check_last_dim(action, ACTION_DIM, "action", "v_mps, w_radps")
    current = np.asarray(current, dtype=float)
    _check_last_dim(current, ACTION_DIM, "current", "v_mps, w_radps")
    try:
        np.broadcast_shapes(action.shape, current.shape)
    except ValueError:
        raise ValueError(
            f"action {action.shape} and current {current.shape} do not broadcast against each other"
        ) from None
    lo, hi = dynamic_window(current, limits, dt)
    return np.clip(action, lo, hi)


def clip_sequence(
    actions: np.ndarray,
    current: np.ndarray,
    limits: RobotLimits,
    dt: float,
) -> np.ndarray:
    """Make action sequences feasible: clip step t into the window of the clipped step t-1.

    Args:
        actions: (K, T, 2) requested (v_mps, w_radps) per sample and step.
        current: (2,) or (K, 2) velocity before step 0.
        limits: the robot's limits; dt: step length in seconds.

    Returns:
        (K, T, 2) clipped actions: every step within the bounds and within a_max*dt, alpha_max*dt
        of the previous one (for a start velocity inside the bounds).

    Loops over T only (the recursion is inherently sequential); each iteration is vectorised over K.
    """
    actions = np.asarray(actions, dtype=float)
    if actions.ndim != 3 or actions.shape[-1] != ACTION_DIM:
        raise ValueError(f"actions must have shape (K, T, 2) (v_mps, w_radps), got shape {actions.shape}")
    k = actions.shape[0]
    current = np.asarray(current, dtype=float)
    if current.shape not in ((ACTION_DIM,), (k, ACTION_DIM)):
        raise ValueError(f"current must have shape (2,) or (K, 2) = ({k}, 2), got {current.shape}")
    out = np.empty_like(actions)
    previous = np.broadcast_to(current, (k, ACTION_DIM))
    for t in range(actions.shape[1]):
        previous = dynamic_window_clip(actions[:, t], previous, limits, dt)
        out[:, t] = previous
    return out


def transform_poses(poses_local: np.ndarray, frame_pose: np.ndarray) -> np.ndarray:
    """Express poses given in a local frame (e.g. the robot frame) in the parent (world) frame.

    Args:
        poses_local: (..., 3) x_m, y_m, yaw_rad in the local frame.
        frame_pose: (3,) the local frame's pose in the parent frame (x_m, y_m, yaw_rad).

    Returns:
        (..., 3) the same poses in the parent frame (yaw not wrapped).
    """
    poses_local = np.asarray(poses_local, dtype=float)
    _check_last_dim(poses_local, STATE_DIM, "poses_local", "x_m, y_m, yaw_rad")
    frame_pose = np.asarray(frame_pose, dtype=float)
    if frame_pose.shape != (STATE_DIM,):
        raise ValueError(f"frame_pose must have shape (3,) (x_m, y_m, yaw_rad), got {frame_pose.shape}")
    fx, fy, fyaw = frame_pose
    c, s = math.cos(fyaw), math.sin(fyaw)
    x, y, yaw = poses_local[..., 0], poses_local[..., 1], poses_local[..., 2]
    return np.stack([fx + c * x - s * y, fy + s * x + c * y, yaw + fyaw], axis=-1)
