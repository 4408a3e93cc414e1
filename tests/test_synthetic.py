"""Tests of twin.synthetic: the committed crossing crowd is reproducible and well formed."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from twin import synthetic
from twin.people import PeopleReplay, read_tracks

COMMITTED = Path(__file__).resolve().parents[1] / "scenarios" / "crowds" / "crossing.txt"


def test_generator_reproduces_committed_file_byte_for_byte() -> None:
    assert synthetic.CROSSING_PATH == COMMITTED
    expected = COMMITTED.read_bytes()
    assert synthetic.crossing_flows(synthetic.DEFAULT_SEED, 40.0).encode("utf-8") == expected, (
        "scenarios/crowds/crossing.txt is stale: regenerate it with `python -m twin.synthetic`"
    )


def test_module_main_writes_the_same_file(tmp_path: Path) -> None:
    out = tmp_path / "crowds" / "crossing.txt"
    subprocess.run(
        [sys.executable, "-m", "twin.synthetic", "--out", str(out)],
        check=True,
        cwd=COMMITTED.parents[2],
        capture_output=True,
    )
    assert out.read_bytes() == COMMITTED.read_bytes()
    assert list(out.parent.iterdir()) == [out]  # the temporary file was renamed, none left over


def test_seed_changes_the_crowd_and_is_deterministic() -> None:
    a = synthetic.crossing_flows(1, 20.0)
    assert a == synthetic.crossing_flows(1, 20.0)
    assert a != synthetic.crossing_flows(2, 20.0)


def test_committed_file_reads_back_in_format() -> None:
    ts = read_tracks(COMMITTED)
    assert ts.frame_step == 10
    assert (ts.first_frame, ts.last_frame) == (0, 1000)  # 40 s at 0.4 s per 10 frames
    line = COMMITTED.read_text().splitlines()[0].split("\t")
    # Benchmark style: "0.0\t1.0\t7.49\t-3.79": frame and id with one decimal, positions with two.
    assert len(line) == 4 and line[0] == "0.0" and line[2].split(".")[1].__len__() == 2
    assert "-0.00" not in COMMITTED.read_text()


def _rows() -> np.ndarray:
    return np.loadtxt(COMMITTED)  # (N, 4) frame, ped, x, y


def test_nobody_closer_than_half_a_metre() -> None:
    rows = _rows()
    for frame in np.unique(rows[:, 0]):
        p = rows[rows[:, 0] == frame, 2:]
        d = np.linalg.norm(p[:, None] - p[None], axis=-1)
        d[np.diag_indices(len(p))] = np.inf
        assert d.min() > 0.5, f"frame {frame}"


def test_flows_speeds_and_corridor() -> None:
    ts = read_tracks(COMMITTED)
    assert len(ts.tracks) >= 20  # 2 flows x 40 s / 2-3 s, plus those already walking at t = 0
    up = down = 0
    for tr in ts.tracks:
        if tr.frames.size < 2:
            continue
        speed = np.linalg.norm(np.diff(tr.xy, axis=0), axis=1) / 0.4
        assert speed.min() >= 1.0 and speed.max() <= 1.4, f"ped {tr.ped_id}: {speed.min()}..{speed.max()}"
        dy = tr.xy[-1, 1] - tr.xy[0, 1]
        x = tr.xy[:, 0]
        assert np.all(np.abs(tr.xy[:, 1]) <= 5.0)
        if dy > 0:  # the +y flow stays within x in [3, 5]
            assert x.min() >= 3.0 and x.max() <= 5.0
            up += 1
        else:  # the -y flow within x in [6, 8]
            assert x.min() >= 6.0 and x.max() <= 8.0
            down += 1
    assert up >= 10 and down >= 10


def test_replays_over_the_whole_episode() -> None:
    r = PeopleReplay(read_tracks(COMMITTED), seconds_per_step=synthetic.SECONDS_PER_STEP, start_s=0.0, duration_s=40.0)
    xy, vel, vis = r.states(np.arange(0.0, 40.0, 0.1))
    assert vis.any(axis=1).all()  # someone crosses the corridor at every instant
    # tracked velocities: zero at a person's first sample (nothing seen moving yet), 1.0-1.4 m/s after
    first = np.isclose(np.arange(0.0, 40.0, 0.1)[:, None], r.first_seen_s[None, :], atol=1e-9)
    speed = np.linalg.norm(vel, axis=-1)
    assert np.all(speed[vis & first] == 0.0)
    assert speed[vis & ~first].min() >= 1.0 and speed[vis & ~first].max() <= 1.4


def test_write_is_atomic_replace(tmp_path: Path) -> None:
    path = tmp_path / "a.txt"
    path.write_text("old")
    synthetic.write(path, "new\n")
    assert path.read_text() == "new\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_rejects_bad_duration() -> None:
    with pytest.raises(ValueError, match="duration_s"):
        synthetic.crossing_flows(0, float("nan"))
