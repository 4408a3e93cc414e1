"""Predictor evaluation on test windows: ADE/FDE (most likely and best of N) and NLL, one table.

Every row is computed on the same windows in one run. A window's scene is its agent plus the (up
to 5) neighbours tracked at its last observed step, in the agent's frame (the agent at the
origin); B windows are batched as one scene whose neighbour pooling stays inside each window
(`group`). A neighbour's own neighbours are then only the window's people (an approximation for
the neighbours' predictions; the evaluated agent sees exactly its training-time neighbours).
Goals for NAR and for the goal-conditioned NIAR come from ComputeHumanGoals on the goal-free
NIAR, for every agent of the scene (the dataset has no map, so the score is the log-likelihood
alone; the first candidate is the z = 0 trajectory, `include_mode`, as in the planners). The
oracle rows give the evaluated agent its recorded end point as goal and are labelled so; they are
never a reported result, only a bound.

Protocol: the test windows are those of `data.load_windows` (at least 2 observed samples, shorter
histories zero-padded with validity masks, all 12 future steps tracked), so on univ about 16 % of
the windows have fewer than 8 observed samples (`short_histories`; the table's header gives the
count). The standard ETH/UCY protocol uses only full 8-step histories, so these numbers are not
directly comparable with published ones.

Definitions (all errors in metres, over the T = 12 predicted steps of the evaluated agent):
- most likely: NAR rolls out the mean actions (its neighbours too); NIAR decodes z = 0 (the mode of
  its base noise, not necessarily the most probable trajectory);
  constant velocity repeats the last observed displacement.
- best of N: the smallest ADE (and, separately, FDE) of N samples per window. NAR samples its
  actions (noise in every agent), NIAR draws z ~ N(0, I), constant velocity draws from its Gaussian.
- NLL: mean negative log-likelihood per step of the recorded actions (nats per 2-D action). NAR is
  teacher-forced (neighbours as recorded, as in training); NIAR inverts its flow exactly; constant
  velocity is a_t ~ N(last displacement, s_t^2 I) with s_t fitted on the training windows.

Shapes: N windows, B per batch, A agents in the batch's scenes, T horizon, S samples.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch

from planner.models import common, data
from planner.models.goals import compute_human_goals
from planner.models.nar import NAR
from planner.models.niar import NIAR, NIARScene

ROWS = (
    ("cv", "constant velocity", False),
    ("niar_free", "NIAR, goal-free", False),
    ("niar_chg", "NIAR, goals from ComputeHumanGoals", False),
    ("nar_chg", "NAR, goals from ComputeHumanGoals", False),
    ("niar_oracle", "NIAR, recorded end point as goal (ORACLE)", True),
    ("nar_oracle", "NAR, recorded end point as goal (ORACLE)", True),
)


@dataclass(frozen=True)
class Metrics:
    """Means over the windows (m, and nats per step)."""

    ade: float
    fde: float
    ade_best: float
    fde_best: float
    nll: float


def subset(windows: data.Windows, n: int, seed: int) -> data.Windows:
    """A seeded random subset of at most `n` windows, in their original order."""
    if n >= len(windows):
        return windows
    idx = torch.randperm(len(windows), generator=torch.Generator().manual_seed(seed))[:n]
    return windows.subset(np.sort(idx.numpy()))


def fit_cv_noise(windows: data.Windows) -> torch.Tensor:
    """(T,) isotropic std (m) per step of the recorded actions around the last observed displacement.

    The maximum-likelihood s_t^2 = mean over windows and both axes of (a_t - v)^2, on training windows.
    """
    t = windows.tensors()
    v = common.last_step(t["hist"], t["hist_valid"])
    pos = torch.cat([t["hist"][:, -1:], t["fut"]], 1)
    err = pos[:, 1:] - pos[:, :-1] - v[:, None]
    return err.pow(2).mean((0, 2)).sqrt().clamp(min=common.MIN_STD_M)


def scene_agents(
    batch: dict[str, torch.Tensor],
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Flatten B windows into one scene of A agents: each window's agent and its tracked neighbours.

    Coordinates stay those of each window (its agent's frame); `group` keeps every window's agents
    among themselves. Returns hist_xy (A, O, 2), hist_valid (A, O), group (A,) long, ego (B,) long,
    the index of each window's own agent among the A, and the agents' tracked velocities (A, 2)
    (zero where the batch has none).
    """
    B, n_obs = batch["hist"].shape[:2]
    hist = torch.cat([batch["hist"][:, None], batch["nb_hist"]], 1)  # (B, 6, O, 2)
    valid = torch.cat([batch["hist_valid"][:, None], batch["nb_hist_valid"]], 1)
    if "vel" in batch:
        vel = torch.cat([batch["vel"][:, None], batch["nb_vel"]], 1)  # (B, 6, 2)
    else:
        vel = torch.zeros(hist.shape[0], hist.shape[1], 2, dtype=hist.dtype)
    present = valid[:, :, -1].clone()
    present[:, 0] = True
    count = present.sum(1)
    ego = torch.cumsum(count, 0) - count
    group = torch.arange(B).repeat_interleave(count)
    return hist[present], valid[present], group, ego, vel[present]


def _errors(pred: torch.Tensor, fut: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """ADE and FDE (S, B) of predictions (S, T, B, 2) against the recorded futures (B, T, 2)."""
    d = (pred - fut.transpose(0, 1)[None]).norm(dim=-1)  # (S, T, B)
    return d.mean(1), d[:, -1]


class _Sums:
    def __init__(self) -> None:
        self.sums = np.zeros(5)
        self.n = 0

    def add(self, ml: torch.Tensor, best: torch.Tensor, nll: torch.Tensor) -> None:
        """ml (2, 1, B) ADE/FDE of the most likely prediction; best (2, S, B) of the samples; nll (B,)."""
        b = nll.shape[0]
        self.sums += np.array(
            [
                float(ml[0].sum()),
                float(ml[1].sum()),
                float(best[0].min(0).values.sum()),
                float(best[1].min(0).values.sum()),
                float(nll.sum()),
            ]
        )
        self.n += b

    def result(self) -> Metrics:
        return Metrics(*(self.sums / max(self.n, 1)).tolist())


def _niar_nll(niar: NIAR, batch: dict[str, torch.Tensor], goal: torch.Tensor | None) -> torch.Tensor:
    """(B,) NLL per step of each window under NIAR (goal (B, 2) agent frame, or None: goal-free)."""
    n = batch["hist"].shape[0]
    has_goal = torch.full((n,), goal is not None)
    cond = niar.conditioning(niar.window_context(batch), torch.zeros(n, 2) if goal is None else goal, has_goal)
    pos = torch.cat([batch["hist"][:, -1:], batch["fut"]], 1)
    _, lp = niar.invert(cond, pos[:, 1:] - pos[:, :-1])
    return -lp.mean(1)


@torch.no_grad()
def evaluate(
    nar: NAR,
    niar: NIAR,
    windows: data.Windows,
    cv_std: torch.Tensor,
    samples: int = 20,
    goal_samples: int = 20,
    seed: int = 0,
    oracle: bool = True,
    include_mode: bool = True,
    batch_windows: int = 256,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Metrics]:
    """Metrics per row key of `ROWS` (oracle rows only if `oracle`), all on `windows`.

    One torch generator seeded by `seed` draws, batch after batch in a fixed order, the goal samples,
    then the best-of-`samples` draws of each row. `cv_std` from `fit_cv_noise` on training windows.
    """
    g = torch.Generator().manual_seed(seed)
    T = windows.fut.shape[1]
    sums = {key: _Sums() for key, _, is_oracle in ROWS if oracle or not is_oracle}
    t_all = windows.tensors()
    keep = ("hist", "hist_valid", "fut", "goal", "nb_hist", "nb_hist_valid", "nb_fut", "nb_fut_valid", "vel", "nb_vel")
    nar.eval()
    niar.eval()
    for start in range(0, len(windows), batch_windows):
        batch = {k: t_all[k][start : start + batch_windows] for k in keep}
        B = batch["hist"].shape[0]
        fut = batch["fut"]
        hist_xy, hist_valid, group, ego, vel = scene_agents(batch)  # ego: the evaluated agents among the A
        A = hist_xy.shape[0]

        # ---- constant velocity ----
        v = common.last_step(batch["hist"], batch["hist_valid"])  # (B, 2)
        steps = torch.arange(1, T + 1, dtype=v.dtype)
        cv_ml = (steps[:, None, None] * v[None])[None]  # (1, T, B, 2)
        eps = torch.randn((samples, T, B, 2), generator=g) * cv_std[None, :, None, None]
        cv_s = (v[None, None] + eps).cumsum(1)
        pos = torch.cat([batch["hist"][:, -1:], fut], 1)
        err = (pos[:, 1:] - pos[:, :-1] - v[:, None]) / cv_std[None, :, None]  # (B, T, 2)
        cv_nll = -(common.standard_log_prob(err) - 2.0 * torch.log(cv_std)[None]).mean(1)
        sums["cv"].add(torch.stack(_errors(cv_ml, fut)), torch.stack(_errors(cv_s, fut)), cv_nll)

        # ---- NIAR: goals by ComputeHumanGoals for every agent, then the rows ----
        nscene = niar.encode_scene(hist_xy, hist_valid, group, velocity=vel)
        goals = compute_human_goals(niar, nscene, goal_samples, g, include_mode=include_mode)  # (A, 2)
        # NIAR predicts each person alone given the scene's context: only the evaluated agents are sampled
        escene = NIARScene(nscene.origin[ego], nscene.rot[ego], nscene.context[ego])
        z0 = torch.zeros((1, T, B, 2))
        zs = torch.randn((samples, T, B, 2), generator=g)
        ego_goal = goals[ego]  # the evaluated agents' goals, in their own frames (origin 0)
        for key, goal_b in (("niar_free", None), ("niar_chg", ego_goal)):
            ml, _ = niar.sample_scene(escene, goal_b, z0)
            smp, _ = niar.sample_scene(escene, goal_b, zs)
            sums[key].add(torch.stack(_errors(ml, fut)), torch.stack(_errors(smp, fut)), _niar_nll(niar, batch, goal_b))

        # ---- NAR with the same goals ----
        ascene = nar.encode_scene(hist_xy, hist_valid, group)
        noise = torch.randn((samples, T, A, 2), generator=g)
        ml, _ = nar.rollout(ascene, goals, 1, T)
        smp, _ = nar.rollout(ascene, goals, samples, T, noise=noise)
        sums["nar_chg"].add(
            torch.stack(_errors(ml[:, :, ego], fut)),
            torch.stack(_errors(smp[:, :, ego], fut)),
            nar.window_nll(batch, ego_goal),
        )

        if oracle:
            true_goal = goals.clone()
            true_goal[ego] = batch["goal"]
            ml, _ = niar.sample_scene(escene, batch["goal"], z0)
            smp, _ = niar.sample_scene(escene, batch["goal"], zs)
            sums["niar_oracle"].add(
                torch.stack(_errors(ml, fut)), torch.stack(_errors(smp, fut)), _niar_nll(niar, batch, batch["goal"])
            )
            ml, _ = nar.rollout(ascene, true_goal, 1, T)
            smp, _ = nar.rollout(ascene, true_goal, samples, T, noise=noise)
            sums["nar_oracle"].add(
                torch.stack(_errors(ml[:, :, ego], fut)),
                torch.stack(_errors(smp[:, :, ego], fut)),
                nar.window_nll(batch, batch["goal"]),
            )
        if progress is not None:
            progress(start + B)
    return {key: s.result() for key, s in sums.items()}


def short_histories(windows: data.Windows) -> int:
    """How many windows have fewer than the full `data.OBS_STEPS` observed samples (zero-padded)."""
    return int((windows.hist_valid.sum(1) < windows.hist_valid.shape[1]).sum())


def markdown_table(
    results: dict[str, Metrics],
    windows: int,
    samples: int,
    goal_samples: int,
    test_files: list[str],
    short_history: int | None = None,
) -> str:
    """The results as a Markdown table, with the percentage change of most-likely ADE/FDE against CV.

    `short_history`: how many of the `windows` have fewer than 8 observed samples (`short_histories`),
    stated in the header (left out if None)."""
    cv = results["cv"]
    short = (
        ""
        if short_history is None
        else f"; {short_history} of them ({100.0 * short_history / max(windows, 1):.1f} %) have fewer than 8"
    )
    lines = [
        f"Univ test split ({', '.join(test_files)}): {windows} windows of up to 8 observed + 12 predicted "
        f"steps of 0.4 s (at least 2 observed, shorter histories zero-padded{short}; the standard "
        "protocol uses only full 8-step histories, so these numbers are not directly comparable with "
        f"published ones). ADE/FDE in m; most likely = NAR mean actions, NIAR z = 0; best of {samples}; "
        f"NLL in nats per step; ComputeHumanGoals with {goal_samples} goal-free NIAR candidates per person "
        "(the first z = 0), log-likelihood score (no map).",
        "",
        f"| model | ADE | FDE | ADE vs CV | FDE vs CV | ADE best-of-{samples} | FDE best-of-{samples} | NLL |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, label, _ in ROWS:
        if key not in results:
            continue
        m = results[key]
        rel = "" if key == "cv" else _relative(m.ade, cv.ade)
        relf = "" if key == "cv" else _relative(m.fde, cv.fde)
        nll = f"{m.nll:.3f}" if math.isfinite(m.nll) else "n/a"
        lines.append(
            f"| {label} | {m.ade:.3f} | {m.fde:.3f} | {rel} | {relf} | {m.ade_best:.3f} | {m.fde_best:.3f} | {nll} |"
        )
    return "\n".join(lines) + "\n"


def _relative(value: float, reference: float) -> str:
    return f"{100.0 * (value / reference - 1.0):+.1f} %" if reference > 0.0 else "n/a"
