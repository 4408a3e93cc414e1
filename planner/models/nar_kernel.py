"""NAR's joint rollout as one compiled loop nest (numba): what `NAR.rollout` runs.

At MPPI-NAR's sizes (800 plans x 6 agents x 12 steps, an LSTM and a pooling MLP 8 wide) the
decoder is about 70 small tensor kernels a step in eager PyTorch, and below a width of 8 their time
is dispatch and memory traffic, not arithmetic. Here the plans go in chunks of `LANES`: the plans
never meet, so a chunk runs its whole horizon with its state in L1, every quantity a (rows, LANES)
block and every innermost loop over the lanes, which LLVM vectorises.

- The widths are constants of the compiled closure (`kernel`): each small matrix-vector product's
  inner loop then has a known length that LLVM unrolls, vectorising the loop over the lanes around
  it; with run-time lengths it stays scalar (about 7x slower).
- `exp` and `log` are polynomials (Cephes' single-precision expf and logf, about 1 ulp) with the
  exponent set by an int/float bitcast (`_as_float`): libm's scalar calls do not vectorise, and a
  vector math library (SVML) rounds differently per CPU. Sigmoid, tanh and softplus build on them.
- No fast-math beyond FMA contraction (`fastmath={"contract"}`): IEEE single precision in program
  order, so the vector width (AVX2 or AVX-512) should not enter the result (expected, not yet checked
  on an AVX2 machine: only an AVX-512 class has an mppi_nar_crossing golden); a CPU without FMA rounds
  differently (the regression fingerprint holds the FP flags and numba's version).
- The plans are padded to whole chunks; the padding computes from zeros and is cut off.

`JIT`, `SCALAR` and `sigmoid` are shared with `planner.collision_kernel`, whose cached kernel inlines
them: numba's cache does not see an edit here from there, so tests/planner/test_critics.py compares
that cached kernel with a fresh compile.

`NAR.step` stays the definition of the policy: tests/planner/test_nar_rollout.py holds this kernel
to the step-by-step loop over `NAR.step`, in float64, over fuzzed scenes. A kernel compiles once per
machine and widths (about 3 s) and is cached beside this file (numba's `cache=True`;
`NUMBA_CACHE_DIR` moves it); a new process loads it in about 0.3 s.
"""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic

# plans per chunk (a row: four AVX-512 or eight AVX2 registers); wider chunks amortise each step's
# per-agent setup, up to where a chunk's state leaves L1
LANES = 64

_F = np.float32
_ZERO, _HALF, _ONE, _TWO = _F(0.0), _F(0.5), _F(1.0), _F(2.0)
# Cephes expf: exp(x) = 2^n exp(r), ln 2 split in two for the reduction
_LOG2E, _LN2_HI, _LN2_LO = _F(1.44269504088896341), _F(0.693359375), _F(-2.12194440e-4)
_EXP_LO, _EXP_HI = _F(-87.0), _F(88.0)  # 2^n stays a normal number
_E5, _E4, _E3 = _F(1.9875691500e-4), _F(1.3981999507e-3), _F(8.3334519073e-3)
_E2, _E1, _E0 = _F(4.1665795894e-2), _F(1.6666665459e-1), _F(5.0000001201e-1)
# Cephes logf on the mantissa in [sqrt(1/2), sqrt(2))
_SQRTHF = _F(0.707106781186547524)
_L8, _L7, _L6 = _F(7.0376836292e-2), _F(-1.1514610310e-1), _F(1.1676998740e-1)
_L5, _L4, _L3 = _F(-1.2420140846e-1), _F(1.4249322787e-1), _F(-1.6668057665e-1)
_L2, _L1, _L0 = _F(2.0000714765e-1), _F(-2.4999993993e-1), _F(3.3333331174e-1)
_SOFTPLUS_LINEAR = _F(20.0)  # torch's softplus threshold: above it, softplus(x) = x
_I127, _I126, _MANTISSA, _HALF_BITS = np.int32(127), np.int32(126), np.int32(-0x7F800001), np.int32(0x3F000000)

JIT = {"cache": True, "error_model": "numpy", "fastmath": {"contract"}, "nogil": True}
# the scalar functions are inlined into the rollout's lane loops, which LLVM then vectorises
SCALAR = dict(JIT, inline="always")


@intrinsic
def _as_float(typingctx, bits):  # noqa: ARG001 - numba's intrinsic signature
    """The float32 whose bits are the int32 `bits` (a bitcast: vectorises, unlike a view of memory)."""

    def codegen(context, builder, signature, args):  # noqa: ARG001
        return builder.bitcast(args[0], ir.FloatType())

    return types.float32(types.int32), codegen


@intrinsic
def _as_int(typingctx, value):  # noqa: ARG001
    """The int32 bits of the float32 `value`."""

    def codegen(context, builder, signature, args):  # noqa: ARG001
        return builder.bitcast(args[0], ir.IntType(32))

    return types.int32(types.float32), codegen


@numba.njit(**SCALAR)
def _exp(x: float) -> float:
    v = min(max(x, _EXP_LO), _EXP_HI)
    n = np.floor(v * _LOG2E + _HALF)
    v = v - n * _LN2_HI - n * _LN2_LO
    p = ((((_E5 * v + _E4) * v + _E3) * v + _E2) * v + _E1) * v + _E0
    return (p * v * v + v + _ONE) * _as_float((np.int32(n) + _I127) << 23)  # times 2^n


@numba.njit(**SCALAR)
def _log(x: float) -> float:
    """log(x) for a positive normal number."""
    bits = _as_int(x)
    e = _F((bits >> 23) - _I126)
    m = _as_float((bits & _MANTISSA) | _HALF_BITS)  # the mantissa in [0.5, 1)
    small = m < _SQRTHF
    e = e - _ONE if small else e
    f = (m + m - _ONE) if small else (m - _ONE)
    z = f * f
    p = (((((((_L8 * f + _L7) * f + _L6) * f + _L5) * f + _L4) * f + _L3) * f + _L2) * f + _L1) * f + _L0
    return f + (f * z * p + e * _LN2_LO - _HALF * z) + e * _LN2_HI


@numba.njit(**SCALAR)
def sigmoid(x: float) -> float:
    return _ONE / (_ONE + _exp(-x))


@numba.njit(**SCALAR)
def _tanh(x: float) -> float:
    return _ONE - _TWO / (_exp(x + x) + _ONE)


@numba.njit(**SCALAR)
def _softplus(x: float) -> float:
    """log(1 + exp(x)), and x itself above torch's threshold 20."""
    return x if x > _SOFTPLUS_LINEAR else _log(_ONE + _exp(x))


@numba.njit(**JIT)
def by_plan(out, ll, plans, xy, xy_ll):  # pragma: no cover - compiled
    """The kernel's chunked results in plan order: xy (plans, T, A, 2) from out (C, T, 2, A, LANES)
    and xy_ll (plans, A) from ll (C, A, LANES), plan k being lane k % LANES of chunk k // LANES (a
    copy: one pass, where a transposing reshape in torch took a strided gather about as long as a
    tenth of the rollout)."""
    lanes = out.shape[4]
    for k in range(plans):
        c, lane = k // lanes, k % lanes
        for t in range(out.shape[1]):
            for a in range(out.shape[3]):
                xy[k, t, a, 0] = out[c, t, 0, a, lane]
                xy[k, t, a, 1] = out[c, t, 1, a, lane]
        for a in range(ll.shape[1]):
            xy_ll[k, a] = ll[c, a, lane]


def kernel(hidden: int, pool: int, slots: int):
    """The rollout compiled for a NAR of these widths and neighbour slots (memoised, cached on disk).

    The widths are compile-time constants of the closure: with them, every small matrix-vector
    product's inner loop has a known length, LLVM unrolls it and vectorises the loop over the lanes
    around it; with run-time lengths it stays scalar (about 7x slower).
    """
    key = (hidden, pool, slots)
    if key not in _kernels:
        _kernels[key] = _compile(*key)
    return _kernels[key]


_kernels: dict[tuple[int, int, int], object] = {}


def _compile(hid: int, pool: int, m_n: int):  # noqa: C901 - one loop nest, kept together for the compiler
    x_n = 4 + pool + hid
    # the LSTM's inputs in blocks whose length is a constant LLVM unrolls: the whole input up to 32,
    # else blocks of 8 (zero-padded), since past ~40 it stops unrolling and the loop runs scalar
    block = x_n if x_n <= 32 else 8
    x_rows = -(-x_n // block) * block

    @numba.njit(**JIT)
    def rollout(
        origin: np.ndarray,
        step0: np.ndarray,
        cos: np.ndarray,
        sin: np.ndarray,
        h0: np.ndarray,
        c0: np.ndarray,
        goals: np.ndarray,
        neighbours: np.ndarray,
        pool_scale: np.ndarray,
        last_neighbours: np.ndarray,
        last_pool_scale: np.ndarray,
        last: int,
        w1: np.ndarray,
        w2: np.ndarray,
        b2: np.ndarray,
        w_in: np.ndarray,
        w_head: np.ndarray,
        b_head: np.ndarray,
        noise: np.ndarray,
        fixed_of: np.ndarray,
        fixed_xy: np.ndarray,
        out: np.ndarray,
        ll: np.ndarray,
    ) -> None:
        """Roll A agents over T steps for C chunks of LANES plans, in place into out and ll.

        Per agent (A,): origin (A, 2), step0 (A, 2) world; cos, sin (A,) of its frame's heading; h0,
        c0 (A, H) decoder state; goals (A, 2) world; neighbours (A, M) int32 agent indices, an empty
        slot repeating a filled one; pool_scale (A,) 0 for an agent without neighbours, else 1.
        Plan `last` (or -1) pools over last_neighbours / last_pool_scale instead (the robot-free one).
        Weights folded as `NAR.rollout` folds them: w1 (P, 5) on [rel position, rel step, 1] (agent
        frame), w2 (P, P), b2 (P,) after the max, w_in (4H, 4 + P + H + 1) on [ego step, goal,
        pooled, h, 1] with gate rows [i, f, o, g], w_head (5, H), b_head (5,) (not yet in metres).
        Plans are chunk-major, plan c * LANES + k at [c, ..., k]: noise (C, T, 2, A, LANES) standard
        normal draws, or (0, ...) for the means; fixed_of (A,) int32: the row of fixed_xy (C, T, 2, F,
        LANES) world positions an agent follows, or -1.
        Out: out (C, T, 2, A, LANES) world positions after each step; ll (C, A, LANES) log-likelihoods.
        The plans never meet, so each chunk runs its whole horizon while its state stays in L1.
        """
        a_n = neighbours.shape[0]
        chunks, horizon = out.shape[0], out.shape[1]
        inv_step = _F(0.5)  # 1 / common.STEP_SCALE
        min_std = _F(0.01)  # common.MIN_STD_M
        log_2pi = _F(1.8378770664093453)  # common.LOG_2PI
        sampled = noise.shape[0] > 0
        last_chunk, last_lane = (last // LANES, last % LANES) if last >= 0 else (-1, 0)

        pos = np.empty((2, a_n, LANES), np.float32)
        step = np.empty((2, a_n, LANES), np.float32)
        pos_next = np.empty((2, a_n, LANES), np.float32)
        step_next = np.empty((2, a_n, LANES), np.float32)
        h = np.empty((hid, a_n, LANES), np.float32)
        c = np.empty((hid, a_n, LANES), np.float32)
        rel = np.empty((4, LANES), np.float32)
        z1 = np.empty((pool, LANES), np.float32)
        lane_scale = np.empty(LANES, np.float32)
        x = np.zeros((x_rows, LANES), np.float32)
        w_x = np.zeros((4 * hid, x_rows + 1), np.float32)
        w_x[:, :x_n] = w_in[:, :x_n]
        w_x[:, x_rows] = w_in[:, x_n]
        gates = np.empty((4 * hid, LANES), np.float32)
        head = np.empty((5, LANES), np.float32)
        act = np.empty((2, LANES), np.float32)

        for ch in range(chunks):
            has_last = ch == last_chunk
            for a in range(a_n):
                for k in range(LANES):
                    pos[0, a, k], pos[1, a, k] = origin[a, 0], origin[a, 1]
                    step[0, a, k], step[1, a, k] = step0[a, 0], step0[a, 1]
                    ll[ch, a, k] = _ZERO
                for i in range(hid):
                    for k in range(LANES):
                        h[i, a, k] = h0[a, i]
                        c[i, a, k] = c0[a, i]
            for t in range(horizon):
                for a in range(a_n):
                    ca, sa = cos[a], sin[a]
                    # ---- pooling over the neighbours, in the agent's frame ----
                    for m in range(m_n):
                        j = neighbours[a, m]
                        for k in range(LANES):
                            dx, dy = pos[0, j, k] - pos[0, a, k], pos[1, j, k] - pos[1, a, k]
                            sx, sy = step[0, j, k] - step[0, a, k], step[1, j, k] - step[1, a, k]
                            rel[0, k] = dx * ca + dy * sa
                            rel[1, k] = dy * ca - dx * sa
                            rel[2, k] = sx * ca + sy * sa
                            rel[3, k] = sy * ca - sx * sa
                        if has_last:
                            k, j = last_lane, last_neighbours[a, m]
                            dx, dy = pos[0, j, k] - pos[0, a, k], pos[1, j, k] - pos[1, a, k]
                            sx, sy = step[0, j, k] - step[0, a, k], step[1, j, k] - step[1, a, k]
                            rel[0, k], rel[1, k] = dx * ca + dy * sa, dy * ca - dx * sa
                            rel[2, k], rel[3, k] = sx * ca + sy * sa, sy * ca - sx * sa
                        for p in range(pool):
                            for k in range(LANES):
                                v = w1[p, 4]
                                for i in range(4):
                                    v += w1[p, i] * rel[i, k]
                                z1[p, k] = max(v, _ZERO)
                        for q in range(pool):
                            for k in range(LANES):
                                v = _ZERO
                                for p in range(pool):
                                    v += w2[q, p] * z1[p, k]
                                x[4 + q, k] = v if m == 0 else max(x[4 + q, k], v)
                    for k in range(LANES):
                        lane_scale[k] = pool_scale[a]
                    if has_last:
                        lane_scale[last_lane] = last_pool_scale[a]
                    for q in range(pool):
                        for k in range(LANES):
                            x[4 + q, k] = (x[4 + q, k] + b2[q]) * lane_scale[k] if m_n > 0 else _ZERO
                    # ---- own inputs: last step and goal, in the agent's frame; the state h ----
                    gx, gy = goals[a, 0], goals[a, 1]
                    for k in range(LANES):
                        sx, sy = step[0, a, k], step[1, a, k]
                        dx, dy = gx - pos[0, a, k], gy - pos[1, a, k]
                        x[0, k] = sx * ca + sy * sa
                        x[1, k] = sy * ca - sx * sa
                        x[2, k] = dx * ca + dy * sa
                        x[3, k] = dy * ca - dx * sa
                    for i in range(hid):
                        for k in range(LANES):
                            x[4 + pool + i, k] = h[i, a, k]
                    # ---- LSTM cell, gates [i, f, o, g] ----
                    for r in range(4 * hid):
                        for i0 in range(0, x_rows, block):
                            for k in range(LANES):
                                v = w_x[r, x_rows] if i0 == 0 else gates[r, k]
                                for i in range(block):
                                    v += w_x[r, i0 + i] * x[i0 + i, k]
                                gates[r, k] = v
                    for i in range(hid):
                        for k in range(LANES):
                            cc = sigmoid(gates[hid + i, k]) * c[i, a, k]
                            cc += sigmoid(gates[i, k]) * _tanh(gates[3 * hid + i, k])
                            c[i, a, k] = cc
                            h[i, a, k] = sigmoid(gates[2 * hid + i, k]) * _tanh(cc)
                    # ---- head: mean and Cholesky factor of the action (m per step, agent frame) ----
                    for r in range(5):
                        for k in range(LANES):
                            v = b_head[r]
                            for i in range(hid):
                                v += w_head[r, i] * h[i, a, k]
                            head[r, k] = v
                    for k in range(LANES):
                        head[0, k] = head[0, k] * inv_step
                        head[1, k] = head[1, k] * inv_step
                        head[2, k] = _softplus(head[2, k]) * inv_step + min_std
                        head[3, k] = _softplus(head[3, k]) * inv_step + min_std
                        head[4, k] = head[4, k] * inv_step
                    # head rows now: mu x, mu y, l11, l22, l21
                    f = fixed_of[a]
                    if f >= 0:
                        for k in range(LANES):
                            dx, dy = fixed_xy[ch, t, 0, f, k] - pos[0, a, k], fixed_xy[ch, t, 1, f, k] - pos[1, a, k]
                            act[0, k] = dx * ca + dy * sa
                            act[1, k] = dy * ca - dx * sa
                    elif sampled:
                        for k in range(LANES):
                            n0, n1 = noise[ch, t, 0, a, k], noise[ch, t, 1, a, k]
                            act[0, k] = head[0, k] + head[2, k] * n0
                            act[1, k] = head[1, k] + head[4, k] * n0 + head[3, k] * n1
                    else:
                        for k in range(LANES):
                            act[0, k] = head[0, k]
                            act[1, k] = head[1, k]
                    # ---- log N(action; mu, L L^T), L^-1 by forward substitution ----
                    for k in range(LANES):
                        e0 = (act[0, k] - head[0, k]) / head[2, k]
                        e1 = (act[1, k] - head[1, k] - head[4, k] * e0) / head[3, k]
                        ll[ch, a, k] -= _HALF * (e0 * e0 + e1 * e1) + _log(head[2, k] * head[3, k]) + log_2pi
                    # ---- back to the world frame (R^T a) and the next state ----
                    for k in range(LANES):
                        s0 = act[0, k] * ca - act[1, k] * sa
                        s1 = act[0, k] * sa + act[1, k] * ca
                        step_next[0, a, k], step_next[1, a, k] = s0, s1
                        pos_next[0, a, k] = pos[0, a, k] + s0
                        pos_next[1, a, k] = pos[1, a, k] + s1
                        out[ch, t, 0, a, k] = pos_next[0, a, k]
                        out[ch, t, 1, a, k] = pos_next[1, a, k]
                pos, pos_next = pos_next, pos
                step, step_next = step_next, step

    return rollout
