"""Tests of twin.people: reading and validating track files, replay in time, mocap writing.

Real-data tests read the ETH/UCY directory from $TWIN_DATA, else the repo's ../shared/datasets/eth_ucy,
and skip with the reason shown (pytest -ra) when it is absent. Hand-worked numbers are in comments.
"""

from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np
import pytest

from twin import names
from twin.body import CapsuleFigure
from twin.people import (
    OFFSTAGE_PITCH_M,
    OFFSTAGE_X0_M,
    OFFSTAGE_Y_M,
    DatasetError,
    PeopleBodies,
    PeopleReplay,
    PeopleState,
    offstage_xy,
    read_recording,
    read_tracks,
    superpose,
)

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("TWIN_DATA", REPO.parent / "shared" / "datasets" / "eth_ucy"))
BAD = Path(__file__).resolve().parent / "data" / "bad_datasets"


def data_file(rel: str) -> Path:
    path = DATA / rel
    if not path.is_file():
        pytest.skip(f"ETH/UCY data not found at {path} (set TWIN_DATA to the dataset directory)")
    return path


def write_tracks(tmp_path: Path, text: str, name: str = "tracks.txt") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ---------------------------------------------------------------------------------------------
# Reading real files


def test_students003_counts_match_source_md() -> None:
    ts = read_tracks(data_file("univ/test/students003.txt"))
    # SOURCE.md's per-file table: 17953 rows, 434 peds, frame ids 0-5400, step 10.
    assert ts.n_rows == 17953
    assert len(ts.tracks) == 434
    assert sum(t.frames.size for t in ts.tracks) == 17953
    assert ts.frame_step == 10
    assert (ts.first_frame, ts.last_frame) == (0, 5400)
    # The file's first line: "0.0\t1.0\t9.0499997139\t6.03809293275".
    t1 = ts.track(1)
    assert t1.frames[0] == 0 and t1.lines[0] == 1
    assert t1.xy[0].tolist() == [9.0499997139, 6.03809293275]
    assert np.all(np.diff(ts.ped_ids) > 0)


def test_obsmat_seq_eth_uses_columns_x_and_y() -> None:
    ts = read_tracks(data_file("originals/ETH/seq_eth/obsmat.txt"), fmt="obsmat")
    # SOURCE.md: 8908 rows, 360 peds, frames 780-12381, step 6 (not the benchmark's 10).
    assert (ts.n_rows, len(ts.tracks), ts.frame_step) == (8908, 360, 6)
    assert (ts.first_frame, ts.last_frame) == (780, 12381)
    # First line: 7.8e+02 1 8.4568443 0 3.5880664 ... -> x = column 2, y = column 4 (not z = 0).
    assert ts.track(1).xy[0].tolist() == [8.4568443, 3.5880664]


def test_obsmat_grouped_by_pedestrian_is_accepted() -> None:
    # OpenTraj's UCY obsmat files list one pedestrian after another (frames restart at each new
    # ped), unlike the frame-sorted benchmark files: obsmat only requires each track in order.
    ts = read_tracks(data_file("originals/UCY/zara01/obsmat.txt"), fmt="obsmat")
    assert (ts.n_rows, len(ts.tracks), ts.frame_step) == (5024, 148, 10)


def test_students03_obsmat_gap_is_a_gap_not_an_error() -> None:
    # One step of 20 frames in students03/obsmat.txt (found by scanning the file): allowed, a gap.
    ts = read_tracks(data_file("originals/UCY/students03/obsmat.txt"), fmt="obsmat")
    assert ts.frame_step == 10
    steps = np.concatenate([np.diff(t.frames) for t in ts.tracks])
    assert set(np.unique(steps).tolist()) == {10, 20}


def test_trackset_is_frozen_and_read_only(tmp_path: Path) -> None:
    ts = read_tracks(write_tracks(tmp_path, "0 1 0.0 0.0\n10 1 0.4 0.0\n"))
    with pytest.raises(dataclasses.FrozenInstanceError):
        ts.frame_step = 5  # type: ignore[misc]
    for a in (ts.tracks[0].frames, ts.tracks[0].xy, ts.tracks[0].lines):
        with pytest.raises(ValueError):
            a[0] = 0


def test_blank_lines_skipped_and_line_numbers_kept(tmp_path: Path) -> None:
    path = write_tracks(tmp_path, "\n0 1 0.0 0.0\n\n   \n10 1 0.4 0.0\n")
    ts = read_tracks(path)
    assert ts.tracks[0].lines.tolist() == [2, 5]
    assert ts.n_rows == 2


# ---------------------------------------------------------------------------------------------
# Malformed files: exact "{path}:{line}: what (fix)" and the field concerned

MALFORMED = [
    # (file, fmt, line, fragments that must appear)
    ("wrong_columns.txt", "eth_ucy", 3, ["3 columns instead of 4", "frame_id ped_id x y"]),
    ("not_a_number.txt", "eth_ucy", 2, ["column 3 (x) is 'abc', not a number"]),
    ("nan_value.txt", "eth_ucy", 2, ["column 4 (y) is 'nan'", "finite"]),
    ("inf_value.txt", "eth_ucy", 2, ["column 3 (x) is 'inf'", "finite"]),
    ("fractional_frame.txt", "eth_ucy", 2, ["frame_id is '10.5', not an integer"]),
    ("fractional_ped.txt", "eth_ucy", 2, ["ped_id is '2.5', not an integer"]),
    # frame 10 ped 1 at lines 3 and 4: both line numbers are given.
    ("duplicate_row.txt", "eth_ucy", 4, ["duplicate row: frame 10 ped_id 1 also at line 3"]),
    # ped 1: frame 10 (line 2), then frame 5 (line 5).
    ("track_backwards.txt", "eth_ucy", 5, ["frame 5 of ped_id 1 goes backwards after its frame 10 at line 2"]),
    # frame 20 (line 3), then frame 10 of another ped (line 4): the file is not sorted by frame.
    ("file_backwards.txt", "eth_ucy", 4, ["frame 10 goes backwards after frame 20 at line 3", "sorted by frame_id"]),
    # ped 2 steps 0 -> 10 -> 25; ped 1 steps 10, 10: the step is 10 (3 of 4 steps), 15 is not a multiple.
    (
        "inconsistent_step.txt",
        "eth_ucy",
        6,
        ["frame step 15 of ped_id 2 (frame 10 at line 4 to frame 25)", "frame step 10", "3 of 4 steps"],
    ),
    ("obsmat_wrong_columns.txt", "obsmat", 1, ["4 columns instead of 8", "frame ped_id x z y v_x v_z v_y"]),
    ("single_samples.txt", "eth_ucy", 1, ["cannot detect the frame step"]),
]


@pytest.mark.parametrize(("name", "fmt", "line", "fragments"), MALFORMED, ids=[m[0] for m in MALFORMED])
def test_malformed_file_message(name: str, fmt: str, line: int, fragments: list[str]) -> None:
    path = BAD / name
    with pytest.raises(DatasetError) as err:
        read_tracks(path, fmt=fmt)  # type: ignore[arg-type]
    msg = str(err.value)
    assert msg.startswith(f"{path}:{line}: "), msg
    assert name in msg
    for fragment in fragments:
        assert fragment in msg, msg
    assert msg.endswith(")"), msg  # the "(how to fix / what was expected)" part
    assert err.value.line == line
    assert isinstance(err.value, ValueError)


@pytest.mark.parametrize("name", ["empty.txt", "blank_lines_only.txt"])
def test_empty_file(name: str) -> None:
    path = BAD / name
    with pytest.raises(DatasetError, match="file is empty") as err:
        read_tracks(path)
    assert str(err.value).startswith(f"{path}: ")
    assert err.value.line is None


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "no_such_file.txt"
    with pytest.raises(DatasetError, match="file not found") as err:
        read_tracks(path)
    assert str(err.value).startswith(f"{path}: ")


# ---------------------------------------------------------------------------------------------
# Replay on hand-worked tracks

# Frame step 10, 0.4 s per step (so frame f is at tau = f / 25 s):
#   ped 1: frames 0, 10, 20 walking +x at 1 m/s (0.4 m per step), then a gap, seen again at 50, 60.
#   ped 2: one lone sample at frame 30.
#   ped 3: stands at (5, 5) for frames 0-20, then walks +y at 0.5 m/s (0.2 m per step).
HAND = """\
0 1 0.0 0.0
0 3 5.0 5.0
10 1 0.4 0.0
10 3 5.0 5.0
20 1 0.8 0.0
20 3 5.0 5.0
30 2 9.0 9.0
30 3 5.0 5.2
50 1 2.0 0.0
60 1 2.4 0.0
"""


@pytest.fixture()
def hand(tmp_path: Path) -> PeopleReplay:
    return PeopleReplay(read_tracks(write_tracks(tmp_path, HAND)), seconds_per_step=0.4, start_s=0.0, duration_s=10.0)


def test_hand_positions_velocities_visibility(hand: PeopleReplay) -> None:
    assert hand.ids.tolist() == [1, 2, 3]
    # t = 0.2 s: halfway between frames 0 and 10 -> ped 1 at (0.2, 0), 1 m/s along +x.
    s = hand.state(0.2)
    assert s.xy[0].tolist() == [0.2, 0.0]
    np.testing.assert_allclose(s.vel[0], [1.0, 0.0], atol=1e-12)
    assert s.visible.tolist() == [True, False, True]  # ped 2 not yet seen
    # t = 0.8 s = frame 20: the sample before the gap; visible, velocity of the arriving segment.
    s = hand.state(0.8)
    assert s.visible[0] and s.xy[0].tolist() == [0.8, 0.0]
    np.testing.assert_allclose(s.vel[0], [1.0, 0.0], atol=1e-12)
    # t = 1.0 s = frame 25: inside ped 1's gap (20 -> 50) -> not visible, zero velocity.
    s = hand.state(1.0)
    assert not s.visible[0] and s.vel[0].tolist() == [0.0, 0.0]
    # t = 1.2 s = frame 30: ped 2's lone sample is visible (no velocity); ped 3 at (5, 5.2).
    s = hand.state(1.2)
    assert s.visible.tolist() == [False, True, True]
    assert s.xy[1].tolist() == [9.0, 9.0] and s.vel[1].tolist() == [0.0, 0.0]
    np.testing.assert_allclose(s.xy[2], [5.0, 5.2], atol=1e-12)
    # ... and ped 3 at its last sample moves with the arriving segment: 0.2 m / 0.4 s = 0.5 m/s.
    np.testing.assert_allclose(s.vel[2], [0.0, 0.5], atol=1e-12)
    assert not hand.state(1.3).visible[1]  # 0.1 s after the lone sample
    assert not hand.state(1.1).visible[1]
    # t = 2.0 s = frame 50: ped 1 seen again; t = 2.4 = frame 60 its last sample; after it, gone.
    assert hand.state(2.0).visible[0] and hand.state(2.4).visible[0]
    np.testing.assert_allclose(hand.state(2.4).xy[0], [2.4, 0.0], atol=1e-12)
    assert not hand.state(2.4 + 1e-6).visible[0]
    assert not hand.state(-0.01).visible.any()  # before anybody's first sample


def test_hand_headings(hand: PeopleReplay) -> None:
    # ped 1 walks +x: heading 0. ped 3 stands still, then walks +y: pi/2 back-filled before it moves.
    s = hand.state(0.2)
    assert s.heading_rad[0] == 0.0
    assert s.heading_rad[2] == pytest.approx(math.pi / 2)
    # In ped 1's gap, its heading is held (the last move was +x).
    assert hand.state(1.0).heading_rad[0] == 0.0
    # ped 2 never moves: it faces the dataset's +x (= the offset yaw, here 0).
    assert hand.state(1.2).heading_rad[1] == 0.0


def test_hand_offset_rotates_and_translates(tmp_path: Path) -> None:
    ts = read_tracks(write_tracks(tmp_path, HAND))
    r = PeopleReplay(
        ts, seconds_per_step=0.4, start_s=0.0, duration_s=10.0, offset_xy=(1.0, 2.0), offset_yaw_rad=math.pi / 2
    )
    s = r.state(0.4)
    # R(90 deg) @ (0.4, 0) + (1, 2) = (0, 0.4) + (1, 2) = (1, 2.4); velocity (1, 0) -> (0, 1).
    np.testing.assert_allclose(s.xy[0], [1.0, 2.4], atol=1e-12)
    np.testing.assert_allclose(s.vel[0], [0.0, 1.0], atol=1e-12)
    assert s.heading_rad[0] == pytest.approx(math.pi / 2)
    # Never moving ped 2 faces the dataset's +x, i.e. the world's offset yaw.
    assert r.state(1.2).heading_rad[1] == pytest.approx(math.pi / 2)


def test_window_selection_and_hiding(tmp_path: Path) -> None:
    ts = read_tracks(write_tracks(tmp_path, HAND))
    # Window [1.0, 1.1] s (frames 25-27.5): ped 1 is in its gap, ped 2 is seen only at 1.2 s,
    # ped 3 walks frames 20 -> 30 -> kept: only ped 3.
    assert PeopleReplay(ts, seconds_per_step=0.4, start_s=1.0, duration_s=0.1).ids.tolist() == [3]
    # Window [1.2, 1.2]: ped 2's lone sample and ped 3's last sample touch it; ped 1 is in its gap.
    r = PeopleReplay(ts, seconds_per_step=0.4, start_s=1.2, duration_s=0.0)
    assert r.ids.tolist() == [2, 3]
    assert r.state(0.0).visible.tolist() == [True, True]
    # Episode-time spans: ped 2 at episode time 0; ped 3 from -1.2 s (frame 0) to 0 (frame 30).
    np.testing.assert_allclose(r.first_seen_s, [0.0, -1.2], atol=1e-12)
    np.testing.assert_allclose(r.last_seen_s, [0.0, 0.0], atol=1e-12)
    assert r.end_s == pytest.approx(1.2)
    # Nobody after frame 60 (2.4 s): an empty replay still answers with (0, ...) arrays.
    empty = PeopleReplay(ts, seconds_per_step=0.4, start_s=3.0, duration_s=5.0)
    assert empty.n_people == 0
    assert empty.state(1.0).xy.shape == (0, 2)
    assert [a.shape for a in empty.states(np.zeros(4))] == [(4, 0, 2), (4, 0, 2), (4, 0)]
    # hide_after_s removes a person after an episode time (the benchmark's replaced person).
    h = PeopleReplay(ts, seconds_per_step=0.4, start_s=0.0, duration_s=10.0, hide_after_s={3: 0.4})
    assert h.state(0.4).visible[h.index_of(3)] and not h.state(0.8).visible[h.index_of(3)]
    with pytest.raises(ValueError, match="ped_id 7"):
        PeopleReplay(ts, seconds_per_step=0.4, start_s=0.0, duration_s=10.0, hide_after_s={7: 0.0})


def test_invalid_replay_arguments(tmp_path: Path) -> None:
    ts = read_tracks(write_tracks(tmp_path, HAND))
    for kwargs in (
        {"seconds_per_step": 0.0},
        {"seconds_per_step": math.inf},
        {"duration_s": -1.0},
        {"start_s": math.nan},
    ):
        args = {"seconds_per_step": 0.4, "start_s": 0.0, "duration_s": 1.0} | kwargs
        with pytest.raises(ValueError):
            PeopleReplay(ts, **args)


# ---------------------------------------------------------------------------------------------
# Replay on a real window


def _window(seconds_per_step: float = 0.4, **kw) -> PeopleReplay:
    ts = read_tracks(data_file("univ/test/students003.txt"))
    # 20 s window starting at frame 1000 (tau = 1000 / 10 * 0.4 = 40 s).
    return PeopleReplay(ts, seconds_per_step=seconds_per_step, start_s=40.0, duration_s=20.0, **kw)


@pytest.mark.parametrize("offset", [((0.0, 0.0), 0.0), ((-3.5, 12.25), 2.1)])
def test_real_window_reproduces_every_sample(offset: tuple[tuple[float, float], float]) -> None:
    (ox, oy), yaw = offset
    r = _window(offset_xy=(ox, oy), offset_yaw_rad=yaw)
    ts = r.tracks
    assert r.n_people > 20  # students003 is dense: dozens of people in any 20 s
    c, s = math.cos(yaw), math.sin(yaw)
    checked = 0
    for i, pid in enumerate(r.ids):
        tr = ts.track(int(pid))
        for f, (x, y) in zip(tr.frames, tr.xy):
            t = (f - ts.first_frame) / ts.frame_step * 0.4 - 40.0
            if not 0.0 <= t <= 20.0 + 1e-9:
                continue
            st = r.state(t)
            expected = (c * x - s * y + ox, s * x + c * y + oy)
            assert st.visible[i]
            assert abs(st.xy[i, 0] - expected[0]) < 1e-9 and abs(st.xy[i, 1] - expected[1]) < 1e-9
            checked += 1
    assert checked > 500


def test_real_window_midpoints_and_velocity() -> None:
    r = _window()
    ts = r.tracks
    for i, pid in enumerate(r.ids[:10]):
        tr = ts.track(int(pid))
        for k in range(tr.frames.size - 1):
            t0 = (tr.frames[k] - ts.first_frame) / ts.frame_step * 0.4 - 40.0
            st = r.state(t0 + 0.2)  # halfway to the next sample (steps are all 10 frames here)
            p0, p1 = tr.xy[k], tr.xy[k + 1]
            np.testing.assert_allclose(st.xy[i], 0.5 * (p0 + p1), rtol=0, atol=1e-12)
            np.testing.assert_allclose(st.vel[i], (p1 - p0) / 0.4, rtol=0, atol=1e-9)
            assert st.visible[i]


def test_real_window_offstage_before_and_after() -> None:
    r = _window()
    # Anybody whose first sample is after episode time 0 is not visible just before it, and
    # anybody whose last sample is before 20 s is not visible just after it.
    later = np.flatnonzero(r.first_seen_s > 0.0)
    gone = np.flatnonzero(r.last_seen_s < 20.0)
    assert later.size and gone.size
    for i in later[:10]:
        assert not r.state(r.first_seen_s[i] - 0.01).visible[i]
        assert r.state(r.first_seen_s[i]).visible[i]
    for i in gone[:10]:
        assert r.state(r.last_seen_s[i]).visible[i]
        assert not r.state(r.last_seen_s[i] + 0.01).visible[i]


def test_states_equals_repeated_state_exactly_but_for_velocities_at_samples() -> None:
    r = _window()
    rng = np.random.default_rng(0)
    # Sample instants, midpoints, random times, before and after the window.
    ts = np.concatenate(
        [
            np.arange(-3.2, 0.0, 0.4),
            np.arange(0.0, 20.4, 0.4) + 0.2,
            rng.uniform(-5.0, 25.0, 40),
            [0.0, 20.0, 1e3, -1e3],
        ]
    )
    xy, vel, vis = r.states(ts)
    assert xy.shape == (ts.size, r.n_people, 2) and vis.shape == (ts.size, r.n_people)
    at_sample = np.abs(ts / 0.4 - np.round(ts / 0.4)) < 1e-9
    for n, t in enumerate(ts):
        st = r.state(float(t))
        assert np.array_equal(xy[n], st.xy)
        assert np.array_equal(vis[n], st.visible)
        if at_sample[n]:  # the tracked velocity is the arriving segment's, as just before the sample
            before = r.state(float(t) - 0.2)
            assert np.array_equal(vel[n], np.where(vis[n][:, None], before.vel, 0.0))
        else:
            assert np.array_equal(vel[n], st.vel)
    assert at_sample.sum() >= 8 and not at_sample.all()
    assert np.all(np.isfinite(xy)) and np.all(np.isfinite(vel))


def test_tracked_velocity_at_a_sample_is_the_one_seen_arriving(hand: PeopleReplay) -> None:
    # What a planner is told (`states`) against what drives the bodies (`state`), on the hand tracks.
    def tracked(t: float) -> np.ndarray:
        return hand.states(np.array([t]))[1][0]

    # t = 0.8 (frame 20): ped 3 has stood since frame 0 and walks off +y at 0.5 m/s from here. The
    # body moves off now; a tracker has not seen it move yet.
    np.testing.assert_allclose(hand.state(0.8).vel[2], [0.0, 0.5], atol=1e-12)
    assert tracked(0.8)[2].tolist() == [0.0, 0.0]
    np.testing.assert_allclose(tracked(1.0)[2], [0.0, 0.5], atol=1e-12)  # mid-segment: both the same
    # t = 0 (ped 1's first sample) and t = 2.0 (seen again after its gap): nothing seen moving yet
    np.testing.assert_allclose(hand.state(0.0).vel[0], [1.0, 0.0], atol=1e-12)
    assert tracked(0.0)[0].tolist() == [0.0, 0.0]
    np.testing.assert_allclose(hand.state(2.0).vel[0], [1.0, 0.0], atol=1e-12)
    assert tracked(2.0)[0].tolist() == [0.0, 0.0]
    # t = 0.4 (frame 10, a straight walk) and t = 2.4 (ped 1's last sample): the arriving 1 m/s
    np.testing.assert_allclose(tracked(0.4)[0], [1.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(tracked(2.4)[0], [1.0, 0.0], atol=1e-12)
    assert tracked(1.2)[1].tolist() == [0.0, 0.0]  # ped 2's lone sample


def test_biwi_eth_time_base_changes_times_not_positions() -> None:
    ts = read_tracks(data_file("eth/test/biwi_eth.txt"))
    # The same 30 steps at 0.4 s (benchmark convention) and at 0.667 s (the real ETH timing).
    fast = PeopleReplay(ts, seconds_per_step=0.4, start_s=100 * 0.4, duration_s=30 * 0.4)
    slow = PeopleReplay(ts, seconds_per_step=0.667, start_s=100 * 0.667, duration_s=30 * 0.667)
    assert fast.ids.tolist() == slow.ids.tolist()
    for k in (0, 7, 30):
        a, b = fast.state(k * 0.4), slow.state(k * 0.667)
        np.testing.assert_allclose(a.xy[a.visible], b.xy[b.visible], rtol=0, atol=1e-9)
        assert a.visible.tolist() == b.visible.tolist()
    # Midway through step 7 positions agree, speeds scale by 0.4 / 0.667 (slower, more human).
    a, b = fast.state(7.5 * 0.4), slow.state(7.5 * 0.667)
    np.testing.assert_allclose(b.vel, a.vel * 0.4 / 0.667, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(b.xy[b.visible], a.xy[a.visible], rtol=0, atol=1e-9)


def test_replay_and_training_windows_share_biwi_eth_time_base(tmp_path: Path) -> None:
    from planner.models import data
    from twin.scenario import Scenario

    # ped 7 at frames 780, 790, ..., 840 with x = 0, 1, ..., 6: one 10-frame step of biwi_eth is 2/3 s,
    # so at episode time t = 0.4 j (j = 0..10) the person is at x = 0.4 j / (2/3) = 0.6 j, which is also
    # the training grid's step 130 + j (frame 780 + 6 j).
    path = write_tracks(tmp_path, "".join(f"{780 + 10 * k} 7 {k}.0 0.0\n" for k in range(7)), "biwi_eth_x.txt")
    sc = Scenario.model_validate(
        {"version": 1, "name": "x", "timeout_s": 4.0, "goal": {"x": 1.0, "y": 0.0}, "people": {"file": path.name}}
    )
    assert sc.people.seconds_per_step == pytest.approx(2.0 / 3.0)
    replay = PeopleReplay(read_tracks(path), seconds_per_step=sc.people.seconds_per_step, start_s=0.0, duration_s=4.0)
    seq = data.read_sequence(path)
    assert seq.valid[:, 0].sum() == 11
    for j in range(11):
        np.testing.assert_allclose(replay.state(0.4 * j).xy[0], seq.xy[j, 0], rtol=0, atol=1e-9)
        assert seq.xy[j, 0, 0] == pytest.approx(0.6 * j, abs=1e-9)
    # any other file name keeps the benchmark's 0.4 s per step
    other = Scenario.model_validate(
        {
            "version": 1,
            "name": "x",
            "timeout_s": 4.0,
            "goal": {"x": 1.0, "y": 0.0},
            "people": {"dataset": "univ/test/students003.txt"},
        }
    )
    assert other.people.seconds_per_step == 0.4


# ---------------------------------------------------------------------------------------------
# Mocap writer


CAPSULE = CapsuleFigure(0.2, 1.7)


def _three_people_model():
    mujoco = pytest.importorskip("mujoco")
    bodies = "".join(
        f'<body name="{names.person_body(i)}" mocap="true">'
        f'<geom name="{names.person_geom(i)}" type="capsule" size="0.2 0.65" pos="0 0 0.85" '
        f'group="{names.GROUP_PEOPLE}"/>'
        "</body>"
        for i in range(3)
    )
    model = mujoco.MjModel.from_xml_string(
        f'<mujoco><worldbody><geom type="plane" size="20 20 0.1"/>{bodies}</worldbody></mujoco>'
    )
    data = mujoco.MjData(model)
    ids = np.array([model.body_mocapid[model.body(names.person_body(i)).id] for i in range(3)])
    return mujoco, model, data, ids


def _geoms(model) -> np.ndarray:
    return np.array([[model.geom(names.person_geom(i)).id] for i in range(3)])


def test_people_bodies_pose_and_offstage() -> None:
    mujoco, model, data, ids = _three_people_model()
    bodies = PeopleBodies(
        model, data, ids, _geoms(model), CAPSULE
    )  # body frames on the floor, capsule centres 0.85 m up
    state = PeopleState(
        t_s=0.0,
        xy=np.array([[1.0, 0.0], [2.0, 0.0], [0.0, 3.0]]),
        vel=np.zeros((3, 2)),
        heading_rad=np.array([0.0, math.pi / 2, math.pi]),
        visible=np.array([True, False, True]),
    )
    bodies.apply(state)
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.mocap_pos[ids[0]], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(data.mocap_quat[ids[0]], [1.0, 0.0, 0.0, 0.0])
    # heading pi -> quat (cos pi/2, 0, 0, sin pi/2) = (0, 0, 0, 1).
    np.testing.assert_allclose(data.mocap_quat[ids[2]], [0.0, 0.0, 0.0, 1.0], atol=1e-15)
    # Invisible person 1 parked at (1e4 + 3 * 1, 1e4, z).
    np.testing.assert_allclose(data.mocap_pos[ids[1]], [OFFSTAGE_X0_M + OFFSTAGE_PITCH_M, OFFSTAGE_Y_M, 0.0])
    assert np.linalg.norm(data.xpos[model.body(names.person_body(1)).id][:2]) > 1e4

    group = np.zeros(6, dtype=np.uint8)
    group[names.GROUP_PEOPLE] = 1
    geomid = np.zeros(1, dtype=np.int32)
    # From the origin along +x: person 0's capsule surface at 1 - 0.2 = 0.8 m.
    d = mujoco.mj_ray(model, data, np.array([0.0, 0.0, 0.85]), np.array([1.0, 0.0, 0.0]), group, 1, -1, geomid)
    assert d == pytest.approx(0.8) and geomid[0] == model.geom(names.person_geom(0)).id
    # Along +y from the origin: person 2 at 3 - 0.2 = 2.8 m.
    d = mujoco.mj_ray(model, data, np.array([0.0, 0.0, 0.85]), np.array([0.0, 1.0, 0.0]), group, 1, -1, geomid)
    assert d == pytest.approx(2.8)
    # Through where person 1 would stand (2, 0), from 1 m to its side: nothing there now.
    for pnt, vec in (([2.0, -1.0, 0.85], [0.0, 1.0, 0.0]), ([2.0, 0.0, 0.85], [0.0, 0.0, -1.0])):
        d = mujoco.mj_ray(model, data, np.array(pnt), np.array(vec), group, 1, -1, geomid)
        assert d == -1.0

    # Visible again: back in place, yawed by pi/2 -> (cos pi/4, 0, 0, sin pi/4).
    bodies.apply(dataclasses.replace(state, visible=np.array([True, True, False])))
    np.testing.assert_allclose(data.mocap_pos[ids[1]], [2.0, 0.0, 0.0])
    np.testing.assert_allclose(data.mocap_quat[ids[1]], [math.sqrt(0.5), 0, 0, math.sqrt(0.5)])
    # Two parked people get distinct places, 3 m apart.
    np.testing.assert_allclose(data.mocap_pos[ids[2]], [OFFSTAGE_X0_M + 2 * OFFSTAGE_PITCH_M, OFFSTAGE_Y_M, 0.0])


def test_parked_people_leave_the_lidars_groups_and_come_back() -> None:
    mujoco, model, data, ids = _three_people_model()
    geoms = [model.geom(names.person_geom(i)).id for i in range(3)]
    bodies = PeopleBodies(model, data, ids, _geoms(model), CAPSULE)
    state = PeopleState(
        0.0, np.array([[1.0, 0.0], [2.0, 0.0], [0.0, 3.0]]), np.zeros((3, 2)), np.zeros(3), np.ones(3, bool)
    )
    bodies.apply(dataclasses.replace(state, visible=np.array([True, False, True])))
    assert model.geom_group[geoms].tolist() == [names.GROUP_PEOPLE, names.GROUP_PARKED, names.GROUP_PEOPLE]
    bodies.apply(dataclasses.replace(state, visible=np.array([False, True, True])))
    assert model.geom_group[geoms].tolist() == [names.GROUP_PARKED, names.GROUP_PEOPLE, names.GROUP_PEOPLE]
    # a reused world: new bodies on the same model find the parked geoms, and set them at the first pose
    again = PeopleBodies(model, data, ids, _geoms(model), CAPSULE)
    again.apply(state)
    assert model.geom_group[geoms].tolist() == [names.GROUP_PEOPLE] * 3
    # the lidar's groups see a person on stage (along +x, person 0's surface at 0.8 m) and skip a geom in
    # the parked group even where it stands in the ray's way
    group = np.zeros(6, dtype=np.uint8)
    group[[names.GROUP_WORLD, names.GROUP_PEOPLE]] = 1
    geomid = np.zeros(1, dtype=np.int32)
    mujoco.mj_forward(model, data)
    ray = (np.array([0.0, 0.0, 0.85]), np.array([1.0, 0.0, 0.0]), group, 1, -1, geomid)
    assert mujoco.mj_ray(model, data, *ray) == pytest.approx(0.8)
    model.geom_group[geoms[0]] = names.GROUP_PARKED
    assert mujoco.mj_ray(model, data, *ray) == pytest.approx(1.8) and geomid[0] == geoms[1]  # person 1 behind it


def test_people_bodies_from_replay(hand: PeopleReplay) -> None:
    mujoco, model, data, ids = _three_people_model()
    bodies = PeopleBodies(model, data, ids, _geoms(model), CAPSULE)
    bodies.apply(hand.state(0.2))  # ped 1 at (0.2, 0) visible, ped 2 unseen, ped 3 at (5, 5)
    np.testing.assert_allclose(data.mocap_pos[ids], [[0.2, 0, 0], [1e4 + 3, 1e4, 0], [5, 5, 0]])
    mujoco.mj_step(model, data)
    assert data.warning.number.sum() == 0


def test_world_compiles_people_where_they_are_parked(tmp_path: Path) -> None:
    from twin import world
    from twin.scenario import Scenario

    sc = Scenario.model_validate(
        {"version": 1, "name": "x", "timeout_s": 1.0, "goal": {"x": 1.0, "y": 0.0}, "people": {"file": "p.txt"}}
    )
    w = world.build(sc, 3)
    bodies = [w.model.body(names.person_body(i)).id for i in range(3)]
    # (1e4, 1e4), (1e4 + 3, 1e4), (1e4 + 6, 1e4): one parking place per person, the replay's own
    np.testing.assert_array_equal(w.model.body_pos[bodies, :2], [[1e4, 1e4], [1e4 + 3, 1e4], [1e4 + 6, 1e4]])
    np.testing.assert_array_equal(w.model.body_pos[bodies, :2], offstage_xy(3))


def test_people_bodies_rejects_bad_ids() -> None:
    _, model, data, ids = _three_people_model()
    with pytest.raises(ValueError, match="distinct"):
        PeopleBodies(model, data, np.array([0, 0]), _geoms(model)[:2], CAPSULE)
    with pytest.raises(ValueError, match=r"\[0, 3\)"):
        PeopleBodies(model, data, np.array([0, 3]), _geoms(model)[:2], CAPSULE)


# ---------------------------------------------------------------------------------------------
# Superposed recordings


def test_superposed_files_keep_their_frames_and_number_people_apart(tmp_path: Path) -> None:
    # the second file's ped 1 becomes 10001, its third 20001; frames (so the clock) are kept, and the
    # earliest frame of any file is dataset time 0
    a = read_tracks(write_tracks(tmp_path, HAND, "a.txt"))
    b = read_tracks(write_tracks(tmp_path, "10 1 3.0 3.0\n20 1 3.4 3.0\n", "b.txt"))
    c = read_tracks(write_tracks(tmp_path, "0 1 7.0 7.0\n10 1 7.0 7.4\n", "c.txt"))
    s = superpose([a, b, c])
    assert s.ped_ids.tolist() == [1, 2, 3, 10001, 20001]
    assert (s.first_frame, s.last_frame, s.frame_step, s.n_rows) == (0, 60, 10, 14)
    assert s.name == "a.txt + b.txt + c.txt" and s.path == a.path and s.sources == (a.path, b.path, c.path)
    assert s.track(10001).frames.tolist() == [10, 20] and s.track(10001).xy.tolist() == [[3.0, 3.0], [3.4, 3.0]]
    # replayed together: at t = 0.6 s (frame 15) b's person is halfway, (3.2, 3.0); a's ped 1 at (0.6, 0)
    st = PeopleReplay(s, seconds_per_step=0.4, start_s=0.0, duration_s=10.0).state(0.6)
    ids = PeopleReplay(s, seconds_per_step=0.4, start_s=0.0, duration_s=10.0).ids.tolist()
    np.testing.assert_allclose(st.xy[ids.index(10001)], [3.2, 3.0], atol=1e-12)
    np.testing.assert_allclose(st.xy[ids.index(1)], [0.6, 0.0], atol=1e-12)
    one = read_recording([a.path])  # one file is just that file
    assert one.sources == () and one.name == "a.txt" and one.ped_ids.tolist() == [1, 2, 3]


def test_superposing_refuses_what_cannot_share_one_clock(tmp_path: Path) -> None:
    a = read_tracks(write_tracks(tmp_path, HAND, "a.txt"))
    coarse = read_tracks(write_tracks(tmp_path, "0 1 0 0\n20 1 1 0\n", "coarse.txt"))
    with pytest.raises(DatasetError, match=r"coarse.txt: .*frame step 20 cannot be superposed on a.txt"):
        superpose([a, coarse])
    off = read_tracks(write_tracks(tmp_path, "5 1 0 0\n15 1 1 0\n", "off.txt"))
    with pytest.raises(DatasetError, match=r"off.txt:1: frame ids start at 5, off the grid"):
        superpose([a, off])
    big = read_tracks(write_tracks(tmp_path, "0 1 0 0\n0 10000 2 2\n10 1 1 0\n10 10000 2 3\n", "big.txt"))
    with pytest.raises(DatasetError, match=r"big.txt:2: ped_id 10000 is outside 0..9999"):
        superpose([a, big])
    with pytest.raises(DatasetError, match=r"a.txt: given twice"):
        superpose([a, coarse, a])
