"""Tests of twin.bench.windows: the rules on a hand-made file, and the 412 UNIV windows pinned.

The real-data tests read the ETH/UCY directory ($TWIN_DATA, else ../shared/datasets/eth_ucy) and
skip with the reason shown (pytest -ra) when it is absent.
"""

from __future__ import annotations

from collections import Counter

import pytest

from tests.helpers import require_data_dir, write_people
from twin.bench.windows import (
    DENSE_TUNE_FILES,
    DENSE_TUNE_RECORDING,
    SCENE_FILES,
    SPLITS,
    TUNE_FILES,
    UNIV_TEST_FILES,
    WINDOWS_VERSION,
    Window,
    canonical_text,
    digest,
    file_windows,
    recording_files,
    recording_tracks,
    split_of,
    split_windows,
    univ_windows,
)
from twin.people import DatasetError


def _walker(ped: int, steps: range, speed_m: float, y: float, skip: int | None = None) -> list:
    """Rows of a person walking along x at `speed_m` per step, x = speed * step, absent at `skip`."""
    return [(10 * k, ped, speed_m * k, y) for k in steps if k != skip]


def test_rules_on_a_hand_made_file(tmp_path):
    # 80 steps (frames 0..790), so starts run 0..80-76 = 4. Start-to-goal distance = 49 steps x speed.
    rows = (
        _walker(1, range(0, 80), 0.17, 0.0)  # 49 x 0.17 = 8.33 m: a candidate at every start
        + _walker(2, range(0, 58), 0.20, 1.0)  # ends at step 57: present through s + 56 only for s <= 1
        + _walker(3, range(3, 80), 0.20, 2.0)  # starts at step 3: a candidate for s >= 3
        + _walker(4, range(0, 80), 0.16, 3.0)  # 49 x 0.16 = 7.84 m < 8: never
        + _walker(6, range(0, 80), 0.20, 4.0, skip=30)  # missing at step 30: never present throughout
    )
    rows.sort()
    write_people(tmp_path, rows, name="hand.txt")
    got = file_windows(tmp_path, "hand.txt")
    # s = 2 has one candidate (1) and is dropped; s = 5 would have two (1, 3) but is past the last start.
    assert got == (
        Window("hand.txt", 0, 70, 560, 760, (1, 2)),
        Window("hand.txt", 10, 80, 570, 770, (1, 2)),
        Window("hand.txt", 30, 100, 590, 790, (1, 3)),
        Window("hand.txt", 40, 110, 600, 790, (1, 3)),  # one step short: ends at the file's last frame
    )
    assert canonical_text(got[:1]) == "hand.txt\t0\t70\t560\t760\t1,2\n"


def test_a_file_too_short_for_one_sequence_has_no_windows(tmp_path):
    # 75 steps: the last start would be 75 - 76 < 0.
    rows = sorted(_walker(1, range(0, 75), 0.2, 0.0) + _walker(2, range(0, 75), 0.2, 1.0))
    write_people(tmp_path, rows, name="s.txt")
    assert file_windows(tmp_path, "s.txt") == ()


def test_a_bad_file_names_file_and_line(tmp_path):
    (tmp_path / "bad.txt").write_text("0\t1\t1.0\t2.0\n10\t1\tx\t2.0\n")
    with pytest.raises(DatasetError, match=r"bad\.txt:2:"):
        file_windows(tmp_path, "bad.txt")


def test_univ_every_frame_is_occupied():
    # The authors index the frames present in a file, the windows index time (frame step 10); the
    # two agree because no frame of either file is empty (students001: 0..4430, students003: 0..5400).
    data = require_data_dir()
    for file, last in zip(UNIV_TEST_FILES, (4430, 5400)):
        frames = {int(float(line.split()[0])) for line in (data / file).read_text().splitlines() if line.strip()}
        assert frames == set(range(0, last + 1, 10))


def test_univ_412_windows_pinned():
    data = require_data_dir()
    windows = univ_windows(data)
    assert Counter(w.file for w in windows) == {UNIV_TEST_FILES[0]: 261, UNIV_TEST_FILES[1]: 151}
    assert sum(len(w.candidates) for w in windows) == 1318
    assert windows[0] == Window(UNIV_TEST_FILES[0], 0, 70, 560, 760, (4, 18, 19, 25, 29, 30, 35))
    # students001's last window is the authors' short last start: 444 steps, start 444 - 76 = 368.
    last_001 = [w for w in windows if w.file == UNIV_TEST_FILES[0]][-1]
    assert last_001 == Window(UNIV_TEST_FILES[0], 3680, 3750, 4240, 4430, (225, 332))
    assert windows[-1] == Window(UNIV_TEST_FILES[1], 4070, 4140, 4630, 4830, (362, 363))
    # A different list needs a new WINDOWS_VERSION (results made on the old one must not mix).
    assert WINDOWS_VERSION == 1
    assert digest(windows) == "ee521dcb1b719c5318726683f85d7e9af67796cb64cb94a67bf5bb91e75f68a6"


def test_the_tune_split_is_other_recordings_pinned():
    # The same protocol on ZARA and uni_examples, never a test recording; 1 candidate suffices there.
    data = require_data_dir()
    windows = split_windows(data, "tune")
    assert not set(TUNE_FILES) & set(UNIV_TEST_FILES)
    assert Counter(w.file for w in windows) == {
        "zara1/test/crowds_zara01.txt": 28,
        "zara2/test/crowds_zara02.txt": 32,
        "univ/train/crowds_zara03_train.txt": 32,
        "univ/val/crowds_zara03_val.txt": 4,
    }  # uni_examples: nobody stays the 57 steps and walks 8 m
    assert sum(len(w.candidates) for w in windows) == 129
    # with the test's rule of 2 candidates ZARA would keep 26 windows
    assert sum(len(file_windows(data, f)) for f in TUNE_FILES) == 26
    assert all(len(w.candidates) >= SPLITS["tune"].min_candidates == 1 for w in windows)
    assert digest(windows) == "a8fcbfcce4ca5ff5229582034aed176feaafb2f2e384ce0e68830f755ca158fc"
    assert split_windows(data, "test") == univ_windows(data)


def test_the_dense_tune_split_is_the_tune_recordings_superposed_pinned():
    # the four tune recordings on one clock (uni_examples and ZARA 03 whole, their train and val cuts
    # joined): 27.5 people on stage at a takeover on average (tune 11, test 48); each person's sequence
    # ends within their own file, so the candidates are exactly the tune split's 129
    data = require_data_dir()
    windows = split_windows(data, "tune-dense")
    assert {w.file for w in windows} == {DENSE_TUNE_RECORDING}
    assert recording_files(DENSE_TUNE_RECORDING) == DENSE_TUNE_FILES and not set(DENSE_TUNE_FILES) & set(
        UNIV_TEST_FILES
    )
    assert len(windows) == 89 and sum(len(w.candidates) for w in windows) == 129
    # the file of each candidate (ped id // 10000): ZARA 01, 02, 03; uni_examples gives none, as in tune
    assert Counter(c // 10_000 for w in windows for c in w.candidates) == {1: 39, 2: 41, 3: 49}
    tune = Counter(w.file for w in split_windows(data, "tune"))
    assert (
        sum(len(w.candidates) for w in split_windows(data, "tune")) == 129
        and tune["zara1/test/crowds_zara01.txt"] == 28
    )
    on_stage = []
    for w in windows:
        tracks = recording_tracks(data, w.file)
        on_stage.append(sum(t.frames[0] <= w.observed_end_frame <= t.frames[-1] for t in tracks.tracks))
    assert 27 < sum(on_stage) / len(on_stage) < 28
    assert digest(windows) == "1509fcf84fe568d114625b7b41327214f103d7c14d28f6311c878a51d9e75165"


def test_the_scenes_split_is_the_rebuilt_scenes_recordings_pinned():
    # ETH, HOTEL and ZARA 01-02 under the tune rules (1 candidate), replayed among their obstacles; the
    # ZARA windows are the tune split's own, so a pick can be compared with and without the obstacles
    from twin.scenes import SCENES

    data = require_data_dir()
    windows = split_windows(data, "scenes")
    assert SCENE_FILES == tuple(s.benchmark for s in SCENES.values())
    assert SPLITS["scenes"].scenes and not any(SPLITS[s].scenes for s in ("test", "tune", "tune-dense"))
    assert Counter(w.file for w in windows) == {
        "eth/test/biwi_eth.txt": 19,
        "hotel/test/biwi_hotel.txt": 3,
        "zara1/test/crowds_zara01.txt": 28,
        "zara2/test/crowds_zara02.txt": 32,
    }
    tune = split_windows(data, "tune")
    assert [w for w in windows if w.file.startswith("zara")] == [w for w in tune if w.file in SCENE_FILES]
    assert digest(windows) == "bed6096028a7c7402972d5bd722b05226333057c459f67ceafc4005df3eb0429"


def test_every_window_file_has_a_split():
    assert {split_of(f) for f in UNIV_TEST_FILES} == {"test"}
    assert {split_of(f) for f in TUNE_FILES} == {"tune"}
    assert split_of(DENSE_TUNE_RECORDING) == "tune-dense"
    # ETH and HOTEL are only in "scenes"; ZARA 01-02 in "tune" first (rows carry their own split)
    assert [split_of(f) for f in SCENE_FILES] == ["scenes", "scenes", "tune", "tune"]
    with pytest.raises(ValueError, match="in no bench split"):
        split_of("univ/train/students001_train.txt")


def test_the_command_offers_the_splits_there_are():
    from twin.bench import benchfile, command

    assert command.SPLIT_NAMES == tuple(SPLITS)
    assert benchfile.json_schema()["properties"]["split"]["enum"] == list(SPLITS)
