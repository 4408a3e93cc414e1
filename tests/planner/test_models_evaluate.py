"""The evaluation itself on hand-checkable windows (fresh, untrained models; no dataset)."""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from planner.models import data, evaluate
from planner.models.nar import NAR
from planner.models.niar import NIAR


def _straight_walkers() -> data.Windows:
    # three people walking straight along +x at 0.5 m per step, 1 m apart sideways, 25 steps;
    # a fourth standing 20 m away
    F = 25
    xy = np.zeros((F, 4, 2))
    for p in range(3):
        xy[:, p, 0] = 0.5 * np.arange(F)
        xy[:, p, 1] = float(p)
    xy[:, 3] = [20.0, 20.0]
    return data.make_windows([data.Sequence("w", xy, np.ones((F, 4), dtype=bool), np.arange(4))])


def test_scene_agents_keep_each_window_to_itself():
    w = _straight_walkers()
    batch = {k: v[:3] for k, v in w.tensors().items()}
    hist, valid, group, ego, _ = evaluate.scene_agents(batch)
    present = 1 + batch["nb_hist_valid"][:, :, -1].sum(1)  # the agent and its tracked neighbours
    assert hist.shape[0] == int(present.sum()) and ego.tolist() == (torch.cumsum(present, 0) - present).tolist()
    assert group.tolist() == torch.arange(3).repeat_interleave(present).tolist()
    torch.testing.assert_close(hist[ego], batch["hist"])


def test_constant_velocity_is_exact_on_straight_walkers_and_all_rows_come_out():
    torch.manual_seed(0)
    w = _straight_walkers()
    std = torch.full((data.PRED_STEPS,), 0.1)
    r = evaluate.evaluate(NAR(), NIAR(), w, std, samples=3, goal_samples=4, seed=0, batch_windows=16)
    assert set(r) == {key for key, _, _ in evaluate.ROWS}
    # windows with a full history move 0.5 m per step, CV repeats it: zero error. Windows whose history
    # is 2..7 samples long are the same (the last step is always observed).
    assert r["cv"].ade < 1e-6 and r["cv"].fde < 1e-6
    # NLL of CV: every action equals the last one, so -log N(0; 0, 0.1^2 I) = log(2 pi 0.01) per step
    assert abs(r["cv"].nll - float(np.log(2 * np.pi * 0.01))) < 1e-4
    for m in r.values():
        assert all(np.isfinite([m.ade, m.fde, m.ade_best, m.fde_best, m.nll]))
    short = evaluate.short_histories(w)
    assert short == int((w.frame < data.OBS_STEPS - 1).sum()) > 0  # windows before step 7 are padded
    table = evaluate.markdown_table(r, len(w), 3, 4, ["w.txt"], short_history=short)
    assert table.count("\n| ") == 7 and "(ORACLE)" in table  # header + 6 rows
    assert f"{short} of them ({100 * short / len(w):.1f} %) have fewer than 8" in table
    assert "not directly comparable" in table and "NIAR z = 0" in table


def test_constant_velocity_by_hand_on_a_walker_who_stops():
    # 0.5 m per step along +x up to step 7, then standing at x = 3.5: the full-history window at step 7
    # has CV predictions 0.5 k for k = 1..12 against a future standing at 0, so the error at step k is
    # 0.5 k: ADE = 0.5 * 6.5 = 3.25 m, FDE = 6 m. Every recorded action is 0, the last observed one 0.5,
    # so with s = 0.01 each step costs 0.5 (0.5 / 0.01)^2 + log(2 pi) + 2 log 0.01 nats.
    F = 20
    xy = np.zeros((F, 1, 2))
    xy[:, 0, 0] = 0.5 * np.minimum(np.arange(F), 7)
    w = data.make_windows([data.Sequence("stop", xy, np.ones((F, 1), dtype=bool), np.arange(1))])
    w = w.subset(w.frame == 7)
    assert len(w) == 1 and w.hist_valid.all()
    torch.manual_seed(0)
    std = torch.full((data.PRED_STEPS,), 0.01)
    r = evaluate.evaluate(NAR(), NIAR(), w, std, samples=5, goal_samples=2, seed=0, oracle=False)["cv"]
    assert abs(r.ade - 3.25) < 1e-5 and abs(r.fde - 6.0) < 1e-5
    assert abs(r.nll - (0.5 * 50.0**2 + np.log(2 * np.pi) + 2 * np.log(0.01))) < 1e-2
    # the samples are the same motion plus 1 cm noise per step: best of 5 within a few cm of the mode
    assert abs(r.ade_best - 3.25) < 0.05 and abs(r.fde_best - 6.0) < 0.1


def _crossing_crowd() -> data.Windows:
    # five people on curved paths through a 4 m square, some entering late (short histories)
    F = 30
    t = np.arange(F, dtype=float)
    xy = np.zeros((F, 5, 2))
    valid = np.ones((F, 5), dtype=bool)
    for p in range(5):
        a = p * 2 * np.pi / 5 + 0.04 * t * (1 if p % 2 else -1)
        xy[:, p] = np.stack([2 * np.cos(a) + 0.1 * t, 2 * np.sin(a) - 0.05 * p * t], -1)
    valid[:4, 1] = False
    xy[:4, 1] = 0.0
    return data.make_windows([data.Sequence("cross", xy, valid, np.arange(5))])


def test_non_oracle_predictions_never_see_the_future(monkeypatch):
    """Perturbing what lies after a window's last observed step (its agent's future, its goals, its
    neighbours' futures and their validity) leaves every prediction of the non-oracle rows bit-identical;
    the oracle rows do change (the perturbation reaches them)."""
    torch.manual_seed(0)
    nar, niar = NAR(), NIAR()  # fresh, small models: no shipped weights involved
    w = _crossing_crowd()
    w = w.subset(np.arange(0, len(w), 3))
    assert (w.nb_fut_valid.any((1, 2))).all() and (w.hist_valid.sum(1) < data.OBS_STEPS).any()
    g = np.random.default_rng(0)
    moved = dataclasses.replace(
        w,
        fut=w.fut + g.normal(0, 1, w.fut.shape),
        goal=w.goal + g.normal(0, 1, w.goal.shape),
        goal_far=w.goal_far + g.normal(0, 1, w.goal_far.shape),
        nb_fut=w.nb_fut + g.normal(0, 1, w.nb_fut.shape),
        nb_fut_valid=g.random(w.nb_fut_valid.shape) < 0.5,
    )
    real_errors = evaluate._errors

    def run(windows: data.Windows) -> list[torch.Tensor]:
        preds: list[torch.Tensor] = []

        def capture(pred, fut):
            preds.append(pred.clone())
            return real_errors(pred, fut)

        monkeypatch.setattr(evaluate, "_errors", capture)
        evaluate.evaluate(
            nar, niar, windows, torch.full((data.PRED_STEPS,), 0.1), samples=3, goal_samples=4, seed=0, batch_windows=8
        )
        return preds

    a, b = run(w), run(moved)
    # per batch, 12 calls in the order of evaluate: cv, niar_free, niar_chg, nar_chg (most likely,
    # samples) and then the two oracle rows
    per_batch = 2 * len(evaluate.ROWS)
    assert len(a) == len(b) == per_batch * -(-len(w) // 8)
    for i, (x, y) in enumerate(zip(a, b)):
        if i % per_batch < 8:
            assert torch.equal(x, y), f"row {evaluate.ROWS[(i % per_batch) // 2][0]} saw the future"
    assert not all(torch.equal(x, y) for i, (x, y) in enumerate(zip(a, b)) if i % per_batch >= 8)


def test_fit_cv_noise_is_the_rms_action_change():
    w = _straight_walkers()
    std = evaluate.fit_cv_noise(w)
    assert std.shape == (data.PRED_STEPS,)
    torch.testing.assert_close(std, torch.full_like(std, 0.01))  # zero error, floored at MIN_STD_M (1 cm)
