"""phi2, the collision critic's cost, as one compiled loop nest (numba): what `CollisionCritic` runs.

In eager PyTorch the cost is about 25 tensor operations over (K plans, T steps, H people), each a
pass through memory. Here each (step, person) pair is one loop over the plans, which LLVM
vectorises: the plans' x and y come in as (T+1, K) rows, the people's as (T+1, H, K') with K' = 1
(a forecast shared by every plan, as constant velocity gives) or K (one per plan, as NAR's best
response gives), both with now's row first.

The arithmetic is the critic's definition (`CollisionCritic`), in float32 in program order with FMA
contraction and nar_kernel's sigmoid (Cephes' expf, about 1 ulp), as the NAR rollout has it: the
cost differs from the eager expression by rounding only (tests/planner/test_critics.py holds the two
together), and the vector width does not enter it. The sum runs per plan in (step, person) order.
Inputs are converted to float32 and nothing is differentiable (the planners sample, they take no
gradients). The kernel inlines nar_kernel's `sigmoid`, which numba's cache does not track: a test
compares the cached kernel with a fresh compile.
"""

from __future__ import annotations

import numba
import numpy as np
import torch

from planner.models.nar_kernel import JIT, SCALAR, sigmoid

_F = np.float32
_ZERO, _ONE, _TINY = _F(0.0), _F(1.0), _F(1e-12)


@numba.njit(**SCALAR)
def _term(r0x, r0y, rx, ry, q0x, q0y, qx, qy, beta, gamma_beta, continuous):  # pragma: no cover - compiled
    """sig(gamma beta - beta d) for one plan, step and person: robot r0 -> r, person q0 -> q."""
    if continuous:  # the closest approach while both move linearly through the step
        ox, oy = r0x - q0x, r0y - q0y
        mx, my = (rx - r0x) - (qx - q0x), (ry - r0y) - (qy - q0y)
        tau = min(max(-(ox * mx + oy * my) / (mx * mx + my * my + _TINY), _ZERO), _ONE)
        cx, cy = ox + mx * tau, oy + my * tau
    else:  # at the step's end
        cx, cy = rx - qx, ry - qy
    return sigmoid(gamma_beta - beta * np.sqrt(cx * cx + cy * cy))


@numba.njit(**JIT)
def _cost(rx, ry, px, py, beta, gamma_beta, continuous, out):  # pragma: no cover - compiled
    """out[k] = sum over t, h of `_term`; rx, ry (T+1, K) and px, py (T+1, H, K') start with now's row.
    The branches sit outside the loops over the plans, whose bodies are then straight-line code."""
    steps, plans = rx.shape[0] - 1, rx.shape[1]
    people = px.shape[1]
    out[:] = _ZERO
    for t in range(1, steps + 1):
        for h in range(people):
            if px.shape[2] == 1:  # one forecast for every plan
                q0x, q0y, qx, qy = px[t - 1, h, 0], py[t - 1, h, 0], px[t, h, 0], py[t, h, 0]
                if continuous:
                    for k in range(plans):
                        r0x, r0y, r1x, r1y = rx[t - 1, k], ry[t - 1, k], rx[t, k], ry[t, k]
                        out[k] += _term(r0x, r0y, r1x, r1y, q0x, q0y, qx, qy, beta, gamma_beta, True)
                else:
                    for k in range(plans):
                        out[k] += _term(_ZERO, _ZERO, rx[t, k], ry[t, k], _ZERO, _ZERO, qx, qy, beta, gamma_beta, False)
            elif continuous:
                for k in range(plans):
                    r0x, r0y, r1x, r1y = rx[t - 1, k], ry[t - 1, k], rx[t, k], ry[t, k]
                    q0x, q0y, qx, qy = px[t - 1, h, k], py[t - 1, h, k], px[t, h, k], py[t, h, k]
                    out[k] += _term(r0x, r0y, r1x, r1y, q0x, q0y, qx, qy, beta, gamma_beta, True)
            else:
                for k in range(plans):
                    r1x, r1y, qx, qy = rx[t, k], ry[t, k], px[t, h, k], py[t, h, k]
                    out[k] += _term(_ZERO, _ZERO, r1x, r1y, _ZERO, _ZERO, qx, qy, beta, gamma_beta, False)


def collision_cost(
    states: torch.Tensor,
    start: torch.Tensor,
    people: torch.Tensor,
    people_now: torch.Tensor,
    beta: float,
    gamma: float,
    continuous: bool,
) -> torch.Tensor:
    """(K,) float32: the sum over steps and people of sig(beta (gamma - d)), d the robot's distance to
    each person (closest within the step with `continuous`, else at its end). states (K, T, >=2) after
    steps 1..T, start (>=2,) now, people (K or 1, T, H, 2) after steps 1..T, people_now (H, 2)."""
    s = states.detach().numpy()
    p = people.detach().numpy()
    k, t_len = s.shape[:2]
    kp, _, h, _ = p.shape
    now = people_now.detach().numpy()
    # the kernel reads without bounds checks: shapes that do not fit are refused here
    if kp not in (1, k) or p.shape[1] != t_len or now.shape != (h, 2):
        raise ValueError(
            f"collision_cost: people {tuple(p.shape)} and people_now {now.shape} do not fit {k} plans of {t_len} "
            "steps: people must be (1 or K, T, H, 2) and people_now (H, 2)"
        )
    # now's row first, so that a step's start and end are rows t-1 and t of one array
    rx, ry = np.empty((2, t_len + 1, k), _F)
    rx[0], ry[0] = (float(v) for v in start[:2].tolist())
    rx[1:], ry[1:] = s[:, :, 0].T, s[:, :, 1].T
    px, py = np.empty((2, t_len + 1, h, kp), _F)
    px[0], py[0] = now[:, 0, None], now[:, 1, None]
    px[1:], py[1:] = p[..., 0].transpose(1, 2, 0), p[..., 1].transpose(1, 2, 0)
    out = np.empty(k, _F)
    _cost(rx, ry, px, py, _F(beta), _F(gamma * beta), bool(continuous), out)
    return torch.from_numpy(out)
