"""`planner.dynamics` on torch tensors, for the torch planners (MPPI, CEM, GCBC).

Same semantics as the numpy functions (tests check they agree), but with the limits resolved once
into tensors, so the hot loop does no Python arithmetic on the limits and no dtype conversions.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from planner.api import RobotLimits
from planner.dynamics import ACTION_DIM, STATE_DIM, RolloutMethod, check_dt


class TorchDynamics:
    """Batched DynamicWindowClipping and unicycle rollout in torch, limits resolved at construction.

    Args:
        limits: the robot's velocity and acceleration limits.
        step_s: the planning step (seconds) over which the accelerations act and each action is held.
        method: "exact" (arc) or "euler" integration, as in `unicycle_rollout`.
        dtype: tensor dtype (float32 is plenty for metres and radians over a few seconds).

    Shapes: K samples, T steps; actions (K, T, 2) as (v_mps, w_radps); states (K, T, 3) as
    (x_m, y_m, yaw_rad) after steps 1..T.
    """

    def __init__(
        self, limits: RobotLimits, step_s: float, method: RolloutMethod = "exact", dtype: torch.dtype = torch.float32
    ) -> None:
        self.step_s = check_dt(step_s, "step_s")
        if method not in ("exact", "euler"):
            raise ValueError(f"method must be 'exact' or 'euler', got {method!r}")
        self.exact = method == "exact"
        if dtype not in (torch.float32, torch.float64):
            raise ValueError(f"dtype must be torch.float32 or torch.float64, got {dtype}")
        self.dtype = dtype
        self.limits = limits
        self.bound_lo = torch.tensor([limits.v_min_mps, -limits.w_max_radps], dtype=dtype)
        self.bound_hi = torch.tensor([limits.v_max_mps, limits.w_max_radps], dtype=dtype)
        self.reach = torch.tensor([limits.a_max_mps2, limits.alpha_max_radps2], dtype=dtype) * self.step_s
        self._limits = (self.bound_lo.numpy(), self.bound_hi.numpy(), self.reach.numpy())  # views, for the kernel

    def window(self, current: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(lo, hi), each like `current` (..., 2): the dynamic window of one step (see `dynamic_window`)."""
        lo = torch.clamp(current - self.reach, min=self.bound_lo, max=self.bound_hi)
        hi = torch.clamp(current + self.reach, min=self.bound_lo, max=self.bound_hi)
        return lo, hi

    def clip(self, action: torch.Tensor, current: torch.Tensor) -> torch.Tensor:
        """DynamicWindowClipping of `action` (..., 2) around `current` (broadcastable, (..., 2))."""
        lo, hi = self.window(current)
        return torch.clamp(action, min=lo, max=hi)

    def clip_sequence(self, actions: torch.Tensor, current: torch.Tensor) -> torch.Tensor:
        """Clip step t into the window of the clipped step t-1, step 0 into that of `current`.

        This is the inner loop of the paper's MPPI (Algorithm 3): per sample and per step the
        clipped velocity becomes the next step's current velocity.

        Args:
            actions: (K, T, 2) requested actions.
            current: (2,) or (K, 2) measured velocity before step 0.

        Returns:
            (K, T, 2) feasible actions.
        """
        if actions.ndim != 3 or actions.shape[-1] != ACTION_DIM:
            raise ValueError(f"actions must have shape (K, T, 2) (v_mps, w_radps), got {tuple(actions.shape)}")
        if tuple(current.shape) not in ((ACTION_DIM,), (actions.shape[0], ACTION_DIM)):
            raise ValueError(
                f"current must have shape (2,) or (K, 2) = ({actions.shape[0]}, 2), got {tuple(current.shape)}"
            )
        # Within the bounds, the window of a feasible previous action is just [prev - reach,
        # prev + reach]: clamping a request that is already within the (convex) bounds toward a
        # previous action that is within them too cannot leave them. So the bounds are applied to
        # every request and the steps after the first are clamped by the rate only; only step 0,
        # whose `current` is a measurement that may lie outside the bounds, gets the full window.
        # One compiled pass (`planner.dynamics_kernel`, imported on first use: nothing else that
        # uses these dynamics needs numba), in the dynamics' own dtype.
        from planner.dynamics_kernel import clip_sequence

        if actions.dtype != self.dtype or current.dtype != self.dtype:
            raise TypeError(
                f"clip_sequence: actions and current must be {self.dtype}, got {actions.dtype}, {current.dtype}"
            )

        def arr(x: torch.Tensor) -> np.ndarray:
            return np.ascontiguousarray(x.detach().numpy())

        window_lo, window_hi = self.window(current.reshape(-1, ACTION_DIM))
        out = torch.empty(actions.shape, dtype=self.dtype)
        clip_sequence(arr(actions), arr(window_lo), arr(window_hi), *self._limits, out.numpy())
        return out

    def track(self, state0: torch.Tensor, current: torch.Tensor, waypoints: torch.Tensor) -> torch.Tensor:
        """Feasible actions (K, T, 2) that follow (K, T, 2) world waypoints, one per step, from
        `state0` (3,) with measured velocity `current` (2,).

        Step by step from where the clipped actions so far have put the robot: the chord to the next
        waypoint, in the robot's frame, becomes the arc through it (`arc_command`; behind the robot,
        a turn on the spot; on it, a stop), clipped into the window of the previous action (`clip`)
        and integrated one step (`rollout`). With the exact rollout a feasible arc or straight line
        is followed exactly. Sequential over T by definition: each request depends on where the last
        one left the robot.
        """
        if waypoints.ndim != 3 or waypoints.shape[-1] != 2:
            raise ValueError(f"waypoints must have shape (K, T, 2) (x_m, y_m), got {tuple(waypoints.shape)}")
        k, t_len = waypoints.shape[:2]
        state = state0.expand(k, STATE_DIM)
        previous = current.expand(k, ACTION_DIM)
        out = waypoints.new_empty(k, t_len, ACTION_DIM)
        for t in range(t_len):
            d = waypoints[:, t] - state[:, :2]
            cos, sin = torch.cos(state[:, 2]), torch.sin(state[:, 2])
            d_robot = torch.stack([cos * d[:, 0] + sin * d[:, 1], cos * d[:, 1] - sin * d[:, 0]], dim=-1)
            previous = self.clip(arc_command(d_robot, self.step_s), previous)
            out[:, t] = previous
            state = self.rollout(state, previous.unsqueeze(1))[:, 0]
        return out

    def rollout(self, state0: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Integrate (K, T, 2) feasible actions from `state0` (3,) or (K, 3); returns (K, T, 3).

        Vectorised over K and T (cumulative sums), as `unicycle_rollout`; yaw is not wrapped.
        """
        if actions.ndim != 3 or actions.shape[-1] != ACTION_DIM:
            raise ValueError(f"actions must have shape (K, T, 2) (v_mps, w_radps), got {tuple(actions.shape)}")
        if tuple(state0.shape) not in ((STATE_DIM,), (actions.shape[0], STATE_DIM)):
            raise ValueError(f"state0 must have shape (3,) or (K, 3), got {tuple(state0.shape)}")
        dt = self.step_s
        v = actions[..., 0]
        dyaw = actions[..., 1] * dt  # (K, T)
        yaw_end = state0[..., 2:3] + torch.cumsum(dyaw, dim=1)
        if self.exact:
            # chord v*dt*sinc(dyaw/2) along the mid-step heading; torch.sinc(x) = sin(pi x)/(pi x)
            step = v * dt * torch.sinc(dyaw * (0.5 / math.pi))
            direction = yaw_end - 0.5 * dyaw
        else:
            step = v * dt
            direction = yaw_end - dyaw
        x = state0[..., 0:1] + torch.cumsum(step * torch.cos(direction), dim=1)
        y = state0[..., 1:2] + torch.cumsum(step * torch.sin(direction), dim=1)
        return torch.stack([x, y, yaw_end], dim=-1)


def arc_command(d_robot: torch.Tensor, step_s: float) -> torch.Tensor:
    """(..., 2) (v_mps, w_radps) of the arcs from the origin, heading +x, through `d_robot` (..., 2)
    (robot frame) in step_s: turning angle phi = 2 atan2(d_y, d_x), arc length s = |d| (phi / 2) /
    sin(phi / 2), (v, w) = (s, phi) / step_s.

    E.g. d = (0.28, 0) in 0.4 s: (0.7, 0). d = (1, 1): phi = pi/2, s = sqrt(2) (pi/4) / sin(pi/4)
    = pi/2 (a quarter circle of radius 1), so (v, w) = (pi/2, pi/2) / step_s.
    Behind the robot (d_x <= 0): (0, phi / step_s), turning on the spot toward it; on the robot
    (|d| < 1e-9 m): (0, 0).
    """
    dx, dy = d_robot[..., 0], d_robot[..., 1]
    chord = torch.hypot(dx, dy)
    phi = 2.0 * torch.atan2(dy, dx)
    # half / sin(half) = 1 / sinc(half / pi), finite at 0; |half| < pi where it is used (d_x > 0)
    s = chord / torch.sinc(phi * (0.5 / math.pi))
    ahead = dx > 0.0
    v = torch.where(ahead, s, torch.zeros_like(s))
    w = torch.where(chord < 1e-9, torch.zeros_like(phi), phi)
    return torch.stack([v, w], dim=-1) / step_s
