"""The shipped weights (planner/weights/) on the univ test split, and NAR's best response.

The comparison with constant velocity runs on a seeded subset of the univ test windows, all rows
on the same windows, goals from ComputeHumanGoals (never the recorded end point).
"""

from __future__ import annotations

import pytest
import torch

from planner.models import common, data, evaluate
from planner.models.nar import NAR
from planner.models.niar import NIAR
from tests.helpers import REPO, require_data_dir

WEIGHTS = REPO / "planner" / "weights"


@pytest.fixture(scope="module")
def shipped() -> tuple[NAR, NIAR]:
    return NAR.load(WEIGHTS / "nar.pt"), NIAR.load(WEIGHTS / "niar.pt")


@pytest.fixture(scope="module")
def univ_test() -> tuple[data.Windows, torch.Tensor]:
    split = data.scene_split(require_data_dir(), "univ")
    # every 5th frame of both test files (fast to cut), then a seeded 600 of those windows
    windows = evaluate.subset(data.load_windows(split.test, frame_stride=5), 600, seed=1)
    # the CV noise only enters CV's NLL and samples, not the most-likely numbers compared here
    return windows, torch.full((data.PRED_STEPS,), 0.1)


def test_shipped_weights_beat_constant_velocity_on_univ(shipped, univ_test):
    torch.set_num_threads(1)
    nar, niar = shipped
    windows, cv_std = univ_test
    r = evaluate.evaluate(nar, niar, windows, cv_std, samples=2, goal_samples=20, seed=0, oracle=False)
    cv = r["cv"]
    for key in ("niar_free", "niar_chg", "nar_chg"):
        m = r[key]
        assert m.ade < cv.ade and m.fde < cv.fde, (key, m, cv)
        assert all(map(lambda v: v == v and abs(v) < 1e6, (m.ade, m.fde, m.ade_best, m.fde_best, m.nll)))


def test_shipped_predictions_are_finite_with_positive_definite_covariances(shipped, univ_test):
    nar, niar = shipped
    windows, _ = univ_test
    batch = {k: v[:200] for k, v in windows.tensors().items()}
    hist, valid, group, _, _ = evaluate.scene_agents(batch)
    with torch.no_grad():
        scene = nar.encode_scene(hist, valid, group)
        A = hist.shape[0]
        h, c, mu, (l11, l21, l22) = nar.step(
            scene.h,
            scene.c,
            torch.zeros(A, 2),
            torch.ones(A, 2),
            torch.zeros(A, 5, 2),
            torch.zeros(A, 5, 2),
            scene.nb_mask,
        )
        xy, ll = nar.rollout(scene, hist[:, -1] + 2.0, 4, 12, noise=torch.randn(4, 12, A, 2))
        nscene = niar.encode_scene(hist, valid, group)
        nxy, lp = niar.sample_scene(nscene, None, torch.randn(4, 12, A, 2))
        mu2, (m11, m21, m22) = niar.decode(niar.conditioning(nscene.context, None), torch.randn(A, 12, 2))
    for t in (mu, xy, ll, nxy, lp, mu2):
        assert torch.isfinite(t).all()
    for a, b, d in ((l11, l21, l22), (m11, m21, m22)):
        L = torch.stack([torch.stack([a, torch.zeros_like(a)], -1), torch.stack([b, d], -1)], -2)
        assert (torch.linalg.eigvalsh(L @ L.transpose(-1, -2)) > 0).all()
        assert (a >= common.MIN_STD_M).all() and (d >= common.MIN_STD_M).all()


def test_nar_best_response_moves_near_people_only(shipped):
    nar, _ = shipped
    # agent 0 = the robot at the origin heading +x; agent 1 walks towards it from 3 m ahead;
    # agent 2 walks the same way 30 m off (no one's neighbour)
    t = torch.arange(8, dtype=torch.float32)[:, None]
    hist = torch.stack(
        [
            torch.cat([0.3 * (t - 7), 0.0 * t], 1),
            torch.cat([3.0 - 0.4 * (t - 7), 0.1 + 0.0 * t], 1),
            torch.cat([30.0 - 0.4 * (t - 7), 30.0 + 0.0 * t], 1),
        ]
    )
    valid = torch.ones(3, 8, dtype=torch.bool)
    goals = torch.tensor([[4.0, 0.0], [-2.0, 0.1], [25.0, 30.0]])
    steps = torch.arange(1, 13, dtype=torch.float32)[:, None]
    stay = torch.zeros(12, 2)[None, :, None].expand(1, 12, 3, 2).clone()
    drive = stay.clone()
    drive[0, :, 0] = torch.cat([0.4 * steps, 0.0 * steps], 1)  # robot drives straight at agent 1
    fixed = torch.tensor([True, False, False])
    with torch.no_grad():
        scene = nar.encode_scene(hist, valid)
        a, _ = nar.rollout(scene, goals, 1, 12, fixed_xy=stay, fixed_mask=fixed)
        b, _ = nar.rollout(scene, goals, 1, 12, fixed_xy=drive, fixed_mask=fixed)
    assert torch.equal(a[0, :, 0], stay[0, :, 0]) and torch.equal(b[0, :, 0], drive[0, :, 0])
    moved = (a[0, :, 1] - b[0, :, 1]).norm(dim=-1).max()
    assert moved > 0.02, moved  # the near person responds to the plan (by more than 2 cm)
    assert torch.equal(a[0, :, 2], b[0, :, 2])  # the far one not at all
