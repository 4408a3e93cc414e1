"""DynamicWindowClipping along a sequence as one compiled loop (numba): what
`TorchDynamics.clip_sequence` runs.

MPPI clips 800 sequences of 12 steps every update, each step in the window of the step before, so in
eager PyTorch it is a dozen dependent clamps over the batch (about 0.3 ms of a 2.5 ms plan step);
here one pass. Clamping is a choice between the value and the bounds, so the result is PyTorch's
to the bit: `torch.clamp`'s max-then-min (a NaN in the value or a bound gives NaN, so a NaN request
spoils the rest of its sequence; a window whose low end passes its high end gives the high end),
the window's ends `previous -/+ reach` in the actions' own precision.
tests/planner/test_torch_dynamics.py compares the two.
"""

from __future__ import annotations

import numba

from planner.costmap_kernel import EXACT  # the same options: no fast-math


@numba.njit(inline="always", **EXACT)
def _clamp(x, lo, hi):  # pragma: no cover - compiled
    """torch.clamp: min(max(x, lo), hi), a NaN in any of them the result."""
    if x != x or lo != lo or hi != hi:
        return x + lo + hi
    if x < lo:
        x = lo
    if x > hi:
        x = hi
    return x


@numba.njit(**EXACT)
def clip_sequence(actions, window_lo, window_hi, lo, hi, reach, out):  # pragma: no cover - compiled
    """out (K, T, 2): actions (K, T, 2) within the bounds [lo, hi] (2,), step 0 also within the
    dynamic window [window_lo, window_hi] (1 or K, 2) of the measured velocity (`TorchDynamics.window`),
    each later step within `reach` (2,) of the one before it."""
    plans, steps = actions.shape[0], actions.shape[1]
    if steps == 0:  # nothing to clip (and no step 0 to read)
        return
    shared = window_lo.shape[0] == 1
    for k in range(plans):
        now = 0 if shared else k
        for d in range(2):
            previous = _clamp(_clamp(actions[k, 0, d], lo[d], hi[d]), window_lo[now, d], window_hi[now, d])
            out[k, 0, d] = previous
            for t in range(1, steps):
                x = _clamp(actions[k, t, d], lo[d], hi[d])
                previous = _clamp(x, previous - reach[d], previous + reach[d])
                out[k, t, d] = previous
