"""The local costmap's per-cell passes as compiled loops (numba): what `planner.costmap` runs.

A planning step's costmap is about 170 x 170 cells. As numpy passes, the bounded distance transform
was a running max and min per row, then two dozen whole-grid minimum passes (one per row offset)
and the people's returns a (points x people) broadcast: about 0.7 ms of each MPPI plan step, most
of it memory traffic of the intermediate arrays. Here each is one loop nest.

- `squared_distance`: the exact squared Euclidean distance transform (in cells), bounded to `n`
  cells. First, in each row, the distance to the nearest occupied cell of the row (a sweep each
  way); then, in each column, the lower envelope of the parabolas dy^2 + dx(row)^2 (Felzenszwalb and
  Huttenlocher, "Distance Transforms of Sampled Functions", Theory of Computing 8, 2012). Only rows
  with an occupied cell within `n` columns enter the envelope: a cell's nearest obstacle at a
  distance <= n is within n columns of it, so every distance <= n is exact, and the rest are +inf.
  The arithmetic is in integers (the envelope's breakpoints as fractions compared by cross
  multiplication), so the result has no rounding at all: any exact method gives the same bits.
- `far_from`: which points lie farther than a radius from every centre, with the squared distance
  as numpy forms it from float64 points, (dx * dx) + (dy * dy) and no contraction, so the same
  points go.
- `lookup` and `along`: the cost under float32 points, and under the S points along each step's
  chord of K plans (phi1's evaluation points), where eager PyTorch took a dozen tensor passes (lerps,
  concatenation, floor, clamp, gather). The arithmetic is PyTorch's: the chord points as
  `torch.lerp` forms them in its AVX2 and AVX-512 kernels (one fused multiply-add from the nearer
  end, the weight's side chosen at 0.5), the cell as floor((x - origin) * (1 / resolution)) in
  float32, clamped onto the grid. `llvm.fma` is exact on every CPU (in software where there is no
  FMA unit), so these are the same bits on every machine; eager `torch.lerp` differs from them only
  in a torch running its kernels without FMA (`ATEN_CPU_CAPABILITY=default`), for weights that are not
  powers of two (1/3, 1/5, ...). tests/planner/test_costmap.py holds both to the eager expressions
  bit for bit on maps whose cells are one float32 ulp wide, where any other rounding shows.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

EXACT = {"cache": True, "nogil": True}  # no fast-math: every result must round as numpy's or torch's


@intrinsic
def _fma(typingctx, a, b, c):  # noqa: ARG001 - numba's intrinsic signature
    """a * b + c rounded once (float32), as `torch.lerp`'s vectorised kernel computes it."""

    def codegen(context, builder, signature, args):  # noqa: ARG001
        f = ir.FloatType()
        fn = builder.module.declare_intrinsic("llvm.fma", [f], ir.FunctionType(f, [f, f, f]))
        return builder.call(fn, args)

    return types.float32(types.float32, types.float32, types.float32), codegen


@numba.njit(inline="always", **EXACT)
def _cost_at(x, y, origin_x, origin_y, inverse, cost):  # pragma: no cover - compiled
    """The cost of the cell under (x, y), float32 throughout, clamped onto the grid."""
    rows, cols = cost.shape
    c = min(max(int(np.floor((x - origin_x) * inverse)), 0), cols - 1)
    r = min(max(int(np.floor((y - origin_y) * inverse)), 0), rows - 1)
    return cost[r, c]


@numba.njit(**EXACT)
def squared_distance(occupied, n, out):  # pragma: no cover - compiled
    """out (rows, cols) float32: the squared distance in cells from each cell centre to the nearest
    occupied cell centre of `occupied` (rows, cols) bool, where it is <= n^2; +inf elsewhere."""
    rows, cols = occupied.shape
    none = np.int64(-1)
    # pass 1: g = dx^2 to the nearest occupied cell in the row, where dx <= n; -1 where none is
    g = np.empty((rows, cols), np.int64)
    for r in range(rows):
        last = none
        for c in range(cols):
            if occupied[r, c]:
                last = c
            g[r, c] = c - last if last >= 0 else n + 1
        following = none
        for c in range(cols - 1, -1, -1):
            if occupied[r, c]:
                following = c
            dx = g[r, c]
            if following >= 0 and following - c < dx:
                dx = following - c
            g[r, c] = dx * dx if dx <= n else none
    # pass 2: per column, the lower envelope of y -> (y - v)^2 + g[v] over the rows v with g >= 0;
    # parabola j is lowest from breakpoint z_j = zn[j] / zd[j] (zd > 0) to the next one
    vertex = np.empty(rows, np.int64)
    zn = np.empty(rows, np.int64)
    zd = np.empty(rows, np.int64)
    limit = n * n
    inf = np.float32(np.inf)
    for c in range(cols):
        top = -1
        for q in range(rows):
            if g[q, c] < 0:
                continue
            fq = g[q, c] + q * q
            while True:
                if top < 0:
                    top = 0
                    vertex[0] = q
                    break
                p = vertex[top]
                num = fq - (g[p, c] + p * p)  # parabolas q and p meet at y = num / den
                den = 2 * (q - p)
                if top > 0 and num * zd[top] <= zn[top] * den:
                    top -= 1  # q is lower than p everywhere p was lowest
                    continue
                top += 1
                vertex[top] = q
                zn[top] = num
                zd[top] = den
                break
        if top < 0:
            for q in range(rows):
                out[q, c] = inf
            continue
        j = 0
        for q in range(rows):
            while j < top and zn[j + 1] <= q * zd[j + 1]:
                j += 1
            p = vertex[j]
            d2 = (q - p) * (q - p) + g[p, c]
            out[q, c] = np.float32(d2) if d2 <= limit else inf


@numba.njit(**EXACT)
def far_from(points, centres, radius_sq, keep):  # pragma: no cover - compiled
    """keep (M,) bool: point m of `points` (M, 2) lies farther than sqrt(radius_sq) from every centre
    of `centres` (H, 2) (a NaN distance is not farther)."""
    for m in range(points.shape[0]):
        ok = True
        for h in range(centres.shape[0]):
            dx = points[m, 0] - centres[h, 0]
            dy = points[m, 1] - centres[h, 1]
            if not (dx * dx + dy * dy > radius_sq):
                ok = False
                break
        keep[m] = ok


@numba.njit(**EXACT)
def costs(squared, table, out):  # pragma: no cover - compiled
    """out (rows, cols) float32: table[squared distance] (`table`'s last entry for +inf and anything
    beyond it), with the outermost ring of cells 0."""
    rows, cols = squared.shape
    last = len(table) - 1
    for r in range(rows):
        for c in range(cols):
            d2 = squared[r, c]
            out[r, c] = table[int(d2)] if d2 < last else table[last]
    for c in range(cols):
        out[0, c] = 0.0
        out[rows - 1, c] = 0.0
    for r in range(rows):
        out[r, 0] = 0.0
        out[r, cols - 1] = 0.0


@numba.njit(**EXACT)
def lookup(xy, origin_x, origin_y, inverse, cost, out):  # pragma: no cover - compiled
    """out (N,) float32: the cost under each of the points xy (N, 2) float32."""
    for i in range(xy.shape[0]):
        out[i] = _cost_at(xy[i, 0], xy[i, 1], origin_x, origin_y, inverse, cost)


@numba.njit(**EXACT)
def along(start_x, start_y, states, fractions, origin_x, origin_y, inverse, cost, out):  # pragma: no cover
    """out (K, T * S) float32: the cost at the S points `fractions` (S,) of the way along each step's
    chord, from the plan's previous position (the start for step 0) to states (K, T, >=2) float32."""
    plans, steps = states.shape[0], states.shape[1]
    half, one = np.float32(0.5), np.float32(1.0)
    for k in range(plans):
        x0, y0 = start_x, start_y
        for t in range(steps):
            x1, y1 = states[k, t, 0], states[k, t, 1]
            dx, dy = x1 - x0, y1 - y0
            for s in range(fractions.shape[0]):
                w = fractions[s]
                if abs(w) < half:  # torch.lerp: from the start below a weight of 0.5, from the end above
                    x, y = _fma(w, dx, x0), _fma(w, dy, y0)
                else:
                    x, y = _fma(w - one, dx, x1), _fma(w - one, dy, y1)
                out[k, t * fractions.shape[0] + s] = _cost_at(x, y, origin_x, origin_y, inverse, cost)
            x0, y0 = x1, y1
