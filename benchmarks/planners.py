"""Planner speed: `mppi` against pytorch_mppi on the same problem, and `cem`, `dwa`, `dwa-pred`.

Prints one JSON object. The problem is the paper's setting: N_s = 800 samples, T = 12 steps of
0.4 s, 5 people within 5 m walking at constant velocity, the LoCoBot limits, plus an 800-beam
scan of a room with a wall segment (tests/planner/toyworld.py builds the observation).

- `mppi_plan_ms`: one full `plan(obs)` call, everything included (people selection, sub-goal,
  local costmap from the scan, sampling, window clipping, rollout, critics, update, PlanInfo), with
  the costs at the 12 step ends as pytorch_mppi's running cost sees them (`substeps: 1`,
  `critics.collision.continuous: false`); `default_mppi_plan_ms` is the planner with its defaults
  (map at 2 points per step, collision at each step's closest approach).
- `mppi_update_ms`: the part pytorch_mppi also does: sample, clip, roll out, score, weight, update,
  on the problem prepared once.
- `pytorch_mppi_command_ms`: `pytorch_mppi.MPPI.command(state)` with the same dynamics (the
  window clipping inside its dynamics function, state augmented by the current velocity; the same
  exact unicycle step), the same running cost (the same costmap look-up, the same collision sigmoid
  over the same predicted people at step t, the same goal distance), K, T, noise and temperature.
  Its costmap and predictions are built once outside the timing, so it is timed on less work than
  `mppi_plan_ms`.
- `pytorch_mppi_command_plus_prepare_ms`: the same plus building the same inputs (people, sub-goal,
  costmap: `SamplingCore.prepare`), which a planner built on pytorch_mppi would also do every step.
- `pytorch_mppi_vectorised_command_ms` (and `..._plus_prepare_ms`): the same with the cost over the
  whole horizon at once (pytorch_mppi's terminal cost over its stored states; the running cost
  zero), its fastest use; checked to give the per-step cost's totals.
- ratios (target <= 0.7): like for like, `mppi_update_ms / pytorch_mppi_command_ms` (the optimiser)
  and `mppi_plan_ms / pytorch_mppi_command_plus_prepare_ms` (the whole step); and the conservative
  `mppi_plan_ms / pytorch_mppi_command_ms` (all of our step against their optimiser alone); and
  issue 14's measure (goal <= 0.35 at 1 thread), `mppi_plan_ms /
  pytorch_mppi_vectorised_command_plus_prepare_ms`.

Threads: our planners set torch to `threads` (default 1) intra-op threads while planning and
restore it after; pytorch_mppi runs with torch's process setting. Both are measured with torch's
default (what a user gets: `torch_default_threads`) and with 1, interleaved call by call so that a
load change on the machine hits both alike. Medians over `REPEATS` calls after a warm-up.

Run: `.venv/bin/python benchmarks/planners.py` (pytorch_mppi: `pip install -e '.[bench]'`).
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from planner.mppi import compute_weights  # noqa: E402
from planner.registry import make  # noqa: E402
from planner.sampling import DTYPE  # noqa: E402
from tests.planner.toyworld import CONTEXT, Walker, make_obs  # noqa: E402

REPEATS = 200
WARMUP = 20
ROOM = [
    ((-2.0, -4.0), (9.0, -4.0)),
    ((9.0, -4.0), (9.0, 4.0)),
    ((9.0, 4.0), (-2.0, 4.0)),
    ((-2.0, 4.0), (-2.0, -4.0)),
    ((3.0, 1.0), (3.0, 2.5)),
]
WALKERS = [
    Walker((2.0, -2.5), (0.0, 1.1)),
    Walker((3.5, 1.5), (-0.2, -1.0)),
    Walker((1.0, 2.0), (1.0, 0.0)),
    Walker((4.0, -0.4), (-1.2, 0.1)),
    Walker((-1.0, -1.5), (0.8, 0.6)),
    Walker((6.5, 0.0), (-1.0, 0.0)),
]


def observation():
    """The benchmark observation at t = 4 s (full people histories), robot moving at 0.5 m/s."""
    return make_obs((0.0, 0.0, 0.1), (0.5, 0.1), (8.0, 0.5), ROOM, WALKERS, t_s=4.0)


def median_ms(times: list[float]) -> float:
    return statistics.median(times) * 1e3


def timed(fn, repeats: int = REPEATS) -> list[float]:
    for _ in range(WARMUP):
        fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def pytorch_mppi_controller(planner, problem, vectorised: bool = False):
    """pytorch_mppi on our problem: same dynamics, costs, K, T, noise and temperature.

    `vectorised`: the same cost over the whole horizon at once, as pytorch_mppi's terminal cost
    (it is given the stored (1, K, T, 5) states), the running cost zero; its fastest use, since the
    per-step cost is T small calls.
    """
    from pytorch_mppi import MPPI

    core = planner.core
    p = planner.params
    dyn = core.dynamics
    dt = dyn.step_s
    costmap = problem.costmap
    people = core.predictor.predict(problem.scene, torch.zeros(1, p.horizon_steps, 3)).xy[0]  # (T, H, 2)
    goal = problem.goal
    collision = next(c for c in core.critics if c.name == "collision")
    beta, gamma, w_coll = collision.beta, collision.gamma, collision.weight
    w_map = next(c for c in core.critics if c.name == "map").weight
    w_goal = next(c for c in core.critics if c.name == "goal").weight

    def dynamics(state, u, t):
        # state (K, 5): x, y, yaw, v, w (the current velocity, for the window)
        a = dyn.clip(u, state[:, 3:5])
        dyaw = a[:, 1] * dt
        step = a[:, 0] * dt * torch.sinc(dyaw * (0.5 / np.pi))
        direction = state[:, 2] + 0.5 * dyaw
        return torch.stack(
            [
                state[:, 0] + step * torch.cos(direction),
                state[:, 1] + step * torch.sin(direction),
                state[:, 2] + dyaw,
                a[:, 0],
                a[:, 1],
            ],
            dim=1,
        )

    def running_cost(state, u, t):
        xy = state[:, :2]
        d = torch.linalg.vector_norm(xy.unsqueeze(1) - people[t], dim=-1)  # (K, H)
        coll = torch.sigmoid((gamma - d) * beta).sum(dim=1)
        return w_map * costmap.lookup(xy) + w_coll * coll + w_goal * torch.linalg.vector_norm(xy - goal, dim=-1)

    def horizon_cost(states, actions):
        xy = states[0, :, :, :2]  # (K, T, 2)
        d = torch.linalg.vector_norm(xy.unsqueeze(2) - people.unsqueeze(0), dim=-1)  # (K, T, H)
        coll = torch.sigmoid((gamma - d) * beta).sum(dim=(1, 2))
        goal_cost = torch.linalg.vector_norm(xy - goal, dim=-1).sum(dim=1)
        return (
            w_map * costmap.lookup(xy.reshape(-1, 2)).reshape(xy.shape[:2]).sum(dim=1)
            + w_coll * coll
            + w_goal * goal_cost
        )

    zero = torch.zeros(p.samples, dtype=DTYPE)
    sigma = torch.diag(core.std**2)
    ctrl = MPPI(
        dynamics,
        (lambda state, u, t: zero) if vectorised else running_cost,
        5,
        sigma,
        num_samples=p.samples,
        horizon=p.horizon_steps,
        lambda_=p.temperature,
        u_min=dyn.bound_lo,
        u_max=dyn.bound_hi,
        step_dependent_dynamics=True,
        terminal_state_cost=horizon_cost if vectorised else None,
    )
    state = torch.cat([problem.start, problem.velocity]).to(DTYPE)
    ctrl.state = state
    return ctrl, lambda: ctrl.command(state)


def main() -> None:
    torch_default = torch.get_num_threads()
    obs = observation()
    out: dict[str, object] = {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "machine": platform.machine(),
        "cpu_count": os.cpu_count(),
        "torch_default_threads": torch_default,
        "repeats": REPEATS,
        "load_average_1min": os.getloadavg()[0],
        "samples": 800,
        "horizon_steps": 12,
        "step_s": 0.4,
        "people": 5,
        "predictor": "constant_velocity",
    }
    # the cost at the step ends only, as pytorch_mppi's running cost sees it
    same_cost = {"substeps": 1, "critics": {"collision": {"continuous": False}}}
    mppi = make("mppi", CONTEXT, **same_cost)
    mppi.reset(0)
    problem = mppi.core.prepare(obs)
    out["people"] = problem.scene.count
    mean = torch.zeros(12, 2, dtype=DTYPE)

    def update():
        with mppi.core.threads():
            noise = torch.randn((800, 12, 2), generator=mppi.core.generator, dtype=DTYPE) * mppi.core.std
            ev = mppi.core.evaluate(problem, mean + noise)
            w = compute_weights(-ev.total, 1.0)
            return mean + torch.einsum("k,ktd->td", w, ev.actions - mean)

    try:
        per_step, theirs = pytorch_mppi_controller(mppi, problem)
        horizon, theirs_vec = pytorch_mppi_controller(mppi, problem, vectorised=True)
        # the two formulations score the same rollouts alike (float32: sums in another order)
        actions = torch.randn((800, 12, 2), generator=torch.Generator().manual_seed(0), dtype=DTYPE) * 0.3
        a, b = (c._compute_rollout_costs(actions)[0] for c in (per_step, horizon))
        assert torch.allclose(a, b, rtol=1e-5, atol=1e-5), float((a - b).abs().max())
    except ImportError:
        theirs = theirs_vec = None
        out["pytorch_mppi"] = "not installed (pip install -e '.[bench]')"
    else:
        import pytorch_mppi

        out["pytorch_mppi"] = getattr(pytorch_mppi, "__version__", "installed")

    for label, threads in ((f"torch_threads_{torch_default}_default", torch_default), ("torch_threads_1", 1)):
        torch.set_num_threads(threads)
        sinks: dict[str, list[float]] = {"mppi_plan_ms": [], "mppi_update_ms": []}
        fns = {"mppi_plan_ms": lambda: mppi.plan(obs), "mppi_update_ms": update}
        if theirs is not None:
            sinks["pytorch_mppi_command_ms"] = []
            fns["pytorch_mppi_command_ms"] = theirs
            # what a planner built on pytorch_mppi would also do each step: prepare the same inputs
            sinks["pytorch_mppi_command_plus_prepare_ms"] = []
            fns["pytorch_mppi_command_plus_prepare_ms"] = lambda: (mppi.core.prepare(obs), theirs())
            sinks["pytorch_mppi_vectorised_command_ms"] = []
            fns["pytorch_mppi_vectorised_command_ms"] = theirs_vec
            sinks["pytorch_mppi_vectorised_command_plus_prepare_ms"] = []
            fns["pytorch_mppi_vectorised_command_plus_prepare_ms"] = lambda: (mppi.core.prepare(obs), theirs_vec())
        for fn in fns.values():
            timed(fn, WARMUP)
        for _ in range(REPEATS):  # interleaved
            for name, fn in fns.items():
                t0 = time.perf_counter()
                fn()
                sinks[name].append(time.perf_counter() - t0)
        row = {name: median_ms(times) for name, times in sinks.items()}
        if theirs is not None:
            row["ratio_update_over_command"] = row["mppi_update_ms"] / row["pytorch_mppi_command_ms"]
            row["ratio_plan_over_command"] = row["mppi_plan_ms"] / row["pytorch_mppi_command_ms"]
            row["ratio_plan_over_command_plus_prepare"] = (
                row["mppi_plan_ms"] / row["pytorch_mppi_command_plus_prepare_ms"]
            )
            # issue 14's measure: the whole step against the vectorised cost plus the same preparation
            row["ratio_plan_over_vectorised_command_plus_prepare"] = (
                row["mppi_plan_ms"] / row["pytorch_mppi_vectorised_command_plus_prepare_ms"]
            )
        out[label] = row
    torch.set_num_threads(torch_default)

    # our planner with torch's own thread setting (threads: 0), for the record
    mppi0 = make("mppi", CONTEXT, threads=0, **same_cost)
    mppi0.reset(0)
    out["mppi_same_cost_plan_ms_threads_param_0"] = median_ms(timed(lambda: mppi0.plan(obs), 100))
    # the defaults (map at 2 points per step, collision at the closest approach) and the others
    for name in ("mppi", "cem", "dwa", "dwa-pred"):
        planner = make(name, CONTEXT)
        planner.reset(0)
        out[f"default_{name}_plan_ms"] = median_ms(timed(lambda planner=planner: planner.plan(obs), 100))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
