"""Training windows on tiny hand-made files: resampling, agent frames, relabelled goals, neighbours."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from planner import tracks
from planner.models import data
from tests.helpers import require_data_dir, write_people


def _rows_of_walkers():
    # ped 1 walks +y at 0.5 m/step from (0, 0), steps 0..24 (frames 0..240);
    # ped 2 walks beside it, 1 m to its right (x = 1), same steps; ped 3 stands 10 m away (too far)
    rows = []
    for k in range(25):
        rows += [(10 * k, 1, 0.0, 0.5 * k), (10 * k, 2, 1.0, 0.5 * k), (10 * k, 3, -10.0, 0.5 * k)]
    return rows


def _walkers(tmp_path):
    return write_people(tmp_path, _rows_of_walkers(), "walkers.txt")


def test_read_on_grid_is_unchanged(tmp_path):
    seq = data.read_sequence(_walkers(tmp_path))
    assert seq.xy.shape == (25, 3, 2) and seq.valid.all()
    assert seq.xy[4, 0].tolist() == [0.0, 2.0]


def test_biwi_eth_is_resampled_to_0p4_s(tmp_path):
    # 10 frames = 0.667 s in biwi_eth: samples at t = 0, 2/3, 4/3, 2 s with x = 0, 1, 2, 3 (1.5 m/s).
    # On the 0.4 s grid t = 0, .4, .8, 1.2, 1.6, 2.0 the walker is at x = 1.5 t = 0, .6, 1.2, 1.8, 2.4, 3.0
    path = write_people(tmp_path, [(10 * k, 7, float(k), 0.0) for k in range(4)], "biwi_eth_train.txt")
    assert tracks.seconds_per_step(path) == pytest.approx(2.0 / 3.0)
    seq = data.read_sequence(path)
    assert seq.valid.shape == (6, 1)
    np.testing.assert_allclose(seq.xy[:, 0, 0], [0.0, 0.6, 1.2, 1.8, 2.4, 3.0], atol=1e-9)


def test_biwi_eth_track_between_grid_points_is_left_out(tmp_path):
    # ped 3's only sample is at frame 10 = 0.667 s = grid step 1.67: no 0.4 s grid point in its span.
    # Ped 4's two samples (frames 10, 20 = steps 1.67, 3.33) hold step 2 and 3.
    rows = [(10 * k, 7, float(k), 0.0) for k in range(4)] + [(10, 3, 5.0, 5.0), (10, 4, 0.0, 1.0), (20, 4, 1.0, 1.0)]
    path = write_people(tmp_path, sorted(rows), "biwi_eth_x.txt")  # benchmark files are sorted by frame
    seq = data.read_sequence(path)
    assert seq.ped_ids.tolist() == [4, 7] and seq.valid.shape == (6, 2)
    assert seq.valid[:, 0].tolist() == [False, False, True, True, False, False]
    np.testing.assert_allclose(seq.xy[2:4, 0, 0], [0.2, 0.8], atol=1e-9)  # x = (k - 5/3) * 0.6 at k = 2, 3
    # at 0.12 s per step, frames 10 and 20 are grid steps 0.3 and 0.6: no grid point in the file
    short = write_people(tmp_path, [(10, 3, 5.0, 5.0), (20, 3, 5.0, 6.0)], "short.txt")
    with pytest.raises(ValueError, match="short.txt: no track has a sample on the 0.4 s grid"):
        data.read_sequence(short, step_s=0.12)


def test_read_uses_the_replays_reader_and_its_errors(tmp_path):
    # the same parser as the twin's replay: a bad row is a DatasetError naming file and line
    bad = write_people(tmp_path, [(0, 1, 0.0, 0.0), (10, 1, 0.4, 0.0), (10, 1, 0.8, 0.0)], "dup.txt")
    with pytest.raises(tracks.DatasetError, match=r"dup.txt:3: duplicate row: frame 10 ped_id 1 also at line 2"):
        data.read_sequence(bad)
    only = write_people(tmp_path, [(10, 3, 5.0, 5.0)], "biwi_eth_y.txt")
    with pytest.raises(tracks.DatasetError, match="biwi_eth_y.txt:1: cannot detect the frame step"):
        data.read_sequence(only)


def test_windows_by_hand(tmp_path):
    seq = data.read_sequence(_walkers(tmp_path))
    w = data.make_windows([seq])
    # peds 1 and 2 qualify at f = 1..12 (two observed steps, twelve future ones, track ends at 24);
    # ped 3 too: the window does not need neighbours
    assert len(w) == 3 * 12
    i = int(np.flatnonzero((w.person == 0) & (w.frame == 7))[0])
    # heading +y, so world +y is agent +x and world +x (ped 2's side) is agent -y
    assert w.yaw[i] == pytest.approx(math.pi / 2)
    assert w.origin[i].tolist() == [0.0, 3.5]
    np.testing.assert_allclose(w.hist[i, :, 0], np.arange(-3.5, 0.01, 0.5), atol=1e-9)
    np.testing.assert_allclose(w.hist[i, :, 1], 0.0, atol=1e-9)
    assert w.hist_valid[i].all()
    np.testing.assert_allclose(w.fut[i, :, 0], np.arange(0.5, 6.01, 0.5), atol=1e-9)
    # hindsight goals: the end of the window (6 m on), and the track's last point 12 steps on at most:
    # step 24 is the track's last sample, 8.5 m from step 7
    np.testing.assert_allclose(w.goal[i], [6.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(w.goal_far[i], [8.5, 0.0], atol=1e-9)
    # one neighbour (ped 2, 1 m to the right); ped 3 is 10 m away
    assert w.nb_hist_valid[i].any(-1).tolist() == [True, False, False, False, False]
    np.testing.assert_allclose(w.nb_hist[i, 0, -1], [0.0, -1.0], atol=1e-9)
    np.testing.assert_allclose(w.nb_fut[i, 0, -1], [6.0, -1.0], atol=1e-9)
    assert not w.nb_fut[i, 1:].any()


def test_short_history_is_zero_padded(tmp_path):
    seq = data.read_sequence(_walkers(tmp_path))
    w = data.make_windows([seq])
    i = int(np.flatnonzero((w.person == 0) & (w.frame == 2))[0])
    # steps 0, 1, 2 exist: the first five of eight observed slots are padding
    assert w.hist_valid[i].tolist() == [False] * 5 + [True] * 3
    assert not w.hist[i, :5].any()
    np.testing.assert_allclose(w.hist[i, 5:, 0], [-1.0, -0.5, 0.0], atol=1e-9)
    # asking for full histories drops the windows that need padding (f < 7)
    full = data.make_windows([seq], min_observed=8)
    assert full.frame.min() == 7 and len(full) == 3 * 6


def test_five_nearest_neighbours_within_five_metres():
    # agent at the origin walking +x; others standing at distances 4.9, 1, 3, 5.5 (too far), 2, 4, 0.5
    dist = [4.9, 1.0, 3.0, 5.5, 2.0, 4.0, 0.5]
    frames = data.OBS_STEPS + data.PRED_STEPS
    xy = np.zeros((frames, 1 + len(dist), 2))
    xy[:, 0, 0] = 0.1 * np.arange(frames) - 0.1 * (data.OBS_STEPS - 1)
    for j, d in enumerate(dist):
        xy[:, j + 1] = (0.0, d)  # left of the agent at the last observed step
    seq = data.Sequence("s", xy, np.ones(xy.shape[:2], dtype=bool), np.arange(xy.shape[1]))
    w = data.make_windows([seq], min_observed=8)
    i = int(np.flatnonzero(w.person == 0)[0])
    # nearest first: 0.5, 1, 2, 3, 4 (4.9 is the sixth, 5.5 is out of range)
    np.testing.assert_allclose(w.nb_hist[i, :, -1, 1], [0.5, 1.0, 2.0, 3.0, 4.0], atol=1e-9)
    np.testing.assert_allclose(w.nb_hist[i, :, -1, 0], 0.0, atol=1e-9)


def test_rotation_augmentation_is_seeded_and_rigid(tmp_path):
    w = data.make_windows([data.read_sequence(_walkers(tmp_path))])
    batch = w.tensors()
    a = data.rotate_batch(batch, torch.Generator().manual_seed(3), math.pi)
    b = data.rotate_batch(batch, torch.Generator().manual_seed(3), math.pi)
    assert torch.equal(a["fut"], b["fut"])
    assert not torch.allclose(a["fut"], batch["fut"])
    # distances are kept: rotation about the agent
    torch.testing.assert_close(a["fut"].norm(dim=-1), batch["fut"].norm(dim=-1))
    torch.testing.assert_close(
        (a["nb_fut"] - a["fut"][:, None]).norm(dim=-1), (batch["nb_fut"] - batch["fut"][:, None]).norm(dim=-1)
    )
    assert not a["nb_hist"][~batch["nb_hist_valid"]].any()


def test_univ_split_files():
    split = data.scene_split(require_data_dir(), "univ")
    assert [p.name for p in split.test] == ["students001.txt", "students003.txt"]
    assert all("students" not in p.name for p in split.train + split.val)
    assert len(split.train) == 6
    # as in the Social-GAN release: univ/train and univ/val hold uni_examples, UCY's university
    # recordings of the same site as students001/003 (planner/weights/README.md says so)
    assert "uni_examples_train.txt" in [p.name for p in split.train]
    assert "uni_examples_val.txt" in [p.name for p in split.val]


def _turner(tmp_path):
    # ped 5 walks +x at 0.4 m per 0.4 s step (1 m/s) for steps 0..20, then turns to +y at the same
    # speed for steps 21..40: position at step k is (0.4 k, 0) up to k = 20, (8, 0.4 (k - 20)) after
    rows = [(10 * k, 5, 0.4 * min(k, 20), 0.4 * max(k - 20, 0)) for k in range(41)]
    return write_people(tmp_path, rows, "turner.txt")


def test_phase_grid_windows_are_a_model_step_apart_at_every_phase(tmp_path):
    seq = data.read_sequence(_turner(tmp_path), grid_s=data.PHASE_GRID_S)
    assert seq.substeps == 4 and seq.xy.shape == (161, 1, 2)  # 40 steps of 0.4 s on a 0.1 s grid
    np.testing.assert_allclose(seq.xy[81, 0], [8.0, 0.1], atol=1e-9)  # 0.1 s after the turn at 8 s
    w = data.make_windows([seq], min_observed=8)
    coarse = data.make_windows([data.read_sequence(_turner(tmp_path))], min_observed=8)
    # on the 0.4 s grid frames 7..28 qualify (8 observed + 12 predicted of 41); on the 0.1 s grid
    # every 0.1 s from 2.8 s to 11.2 s: 4 x 21 + 1
    assert len(coarse) == 22 and len(w) == 85
    # the window whose last observed instant is 0.1 s past the turn (grid 81): its samples are
    # t = 8.1 - 0.4 k, on the straight +x leg but the newest; the agent frame follows the last 0.4 s
    i = int(np.flatnonzero(w.frame == 81)[0])
    heading = math.atan2(0.1, 0.3)  # from (7.7, 0) at 7.7 s to (8, 0.1) at 8.1 s
    assert float(w.yaw[i]) == pytest.approx(heading)
    # the tracked velocity is the current segment's, 1 m/s along +y (the history says 18 deg)
    rot = data.rotation(np.asarray(heading))
    np.testing.assert_allclose(w.vel[i], rot @ np.array([0.0, 1.0]), atol=1e-9)
    np.testing.assert_allclose(w.fut[i, 0], rot @ np.array([8.0 - 8.0, 0.5 - 0.1]), atol=1e-9)
    # at a sample the tracked velocity is the segment arriving there (grid 80, t = 8 s: +x)
    j = int(np.flatnonzero(w.frame == 80)[0])
    np.testing.assert_allclose(w.vel[j], [1.0, 0.0], atol=1e-9)


def test_velocity_is_the_segments_and_zero_when_first_seen(tmp_path):
    # the walkers, and ped 4, who appears at frame 100 (step 10) 1 m to ped 1's left and walks +y too
    rows = [r for r in _rows_of_walkers()] + [(10 * k, 4, -1.0, 0.5 * k) for k in range(10, 25)]
    for grid_s in (data.STEP_S, data.PHASE_GRID_S):
        seq = data.read_sequence(write_people(tmp_path, sorted(rows), "walkers4.txt"), grid_s=grid_s)
        w = data.make_windows([seq])
        n = seq.substeps
        # everyone walks +y at 0.5 m per 0.4 s: 1.25 m/s along the agent's x, at every instant
        np.testing.assert_allclose(w.vel, np.tile([1.25, 0.0], (len(w), 1)), atol=1e-9)
        # ped 1's window ending at step 10: ped 4 (1 m, nearest with ped 2) is at its first sample there
        i = int(np.flatnonzero((w.person == 0) & (w.frame == 10 * n))[0])
        slots = {round(float(v), 6) for v in w.nb_hist[i, :2, -1, 1]}  # agent frame: left is +y
        assert slots == {1.0, -1.0}
        m4 = int(np.flatnonzero(w.nb_hist[i, :, -1, 1] > 0.5)[0])
        assert not w.nb_vel[i, m4].any() and not w.nb_hist_valid[i, m4, :-1].any()
        np.testing.assert_allclose(w.nb_vel[i, 1 - m4], [1.25, 0.0], atol=1e-9)  # ped 2, tracked since 0
        assert not w.nb_vel[i, 2:].any()  # empty slots


def test_velocity_between_coarse_samples_is_the_current_segments(tmp_path):
    # biwi_eth steps last 2/3 s: samples at 0, 2/3, 4/3 s at x = 0, 1, 3 (1.5 then 3 m/s). On the 0.1 s grid
    # the instant 0.7 s lies on the second segment: 3 m/s, not a blend of the two over 0.6..0.7 s
    path = write_people(tmp_path, [(0, 7, 0.0, 0.0), (10, 7, 1.0, 0.0), (20, 7, 3.0, 0.0)], "biwi_eth_v.txt")
    seq = data.read_sequence(path, grid_s=data.PHASE_GRID_S)
    np.testing.assert_allclose(seq.vel[[0, 6, 7, 13], 0, 0], [0.0, 1.5, 3.0, 3.0], atol=1e-9)
    np.testing.assert_allclose(seq.xy[7, 0, 0], 1.0 + 3.0 * (0.7 - 2 / 3), atol=1e-9)


def test_grid_must_divide_the_model_step(tmp_path):
    with pytest.raises(ValueError, match="grid_s must divide the model step 0.4 s"):
        data.read_sequence(_turner(tmp_path), grid_s=0.15)
