"""`twin bench`: argument errors exit 2 before anything runs; a small bench writes its rows and resumes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers import require_data_dir
from twin import cli
from twin.bench import command, runner, windows


def _one_episode(d: Path, out: Path, *flags: str) -> list[str]:
    """`twin bench constant` over one window and one repetition, quiet, into `out`, with `flags`."""
    return [
        "bench",
        "constant",
        "--windows",
        "1",
        "--reps",
        "1",
        *flags,
        "--no-progress",
        "--data-dir",
        str(d),
        "--out",
        str(out),
    ]


@pytest.mark.parametrize(
    "argv, message",
    [
        (["bench", "no-such-planner"], "unknown planner no-such-planner"),
        (["bench", "dwa", "--windows", "0"], "--windows must be 'all' or a whole number in [1, 412]"),
        (["bench", "dwa", "--windows", "few"], "--windows must be 'all'"),
        (["bench", "dwa", "--reps", "0"], "--reps must be >= 1"),
        (["bench", "dwa", "--workers", "2", "--ray", "auto"], "not both"),
    ],
)
def test_bad_arguments_exit_2_and_write_nothing(argv, message, tmp_path: Path, capsys) -> None:
    d = require_data_dir()
    out = tmp_path / "out"
    assert cli.main(argv + ["--data-dir", str(d), "--out", str(out)]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_a_missing_data_directory_exits_2(tmp_path: Path, capsys) -> None:
    assert cli.main(["bench", "dwa", "--data-dir", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_ray_without_the_extra_or_a_cluster_exits_2(tmp_path: Path, capsys) -> None:
    d = require_data_dir()
    assert cli.main(_one_episode(d, tmp_path / "o", "--ray", "127.0.0.1:1")) == 2
    err = capsys.readouterr().err
    assert "--ray needs the ray extra" in err or "cannot connect to a Ray cluster" in err
    assert not (tmp_path / "o").exists()  # nothing ran, so nothing is written


def test_the_window_subset_is_seeded_and_in_list_order() -> None:
    d = require_data_dir()
    ws = windows.univ_windows(d)
    a, b = command.subset(ws, "5", 3), command.subset(ws, "5", 3)
    assert a == b and len(set(a)) == 5
    assert [ws.index(w) for w in a] == sorted(ws.index(w) for w in a)
    assert command.subset(ws, "5", 4) != a
    assert command.subset(ws, "all", 3) == ws


def test_a_small_bench_writes_one_row_per_episode_and_resumes(tmp_path: Path, capsys) -> None:
    d = require_data_dir()
    out = tmp_path / "bench"
    argv = [
        "bench",
        "constant",
        "--windows",
        "2",
        "--reps",
        "1",
        "--workers",
        "1",
        "--seed",
        "5",
        "--no-progress",
        "--data-dir",
        str(d),
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 0
    rows = runner.read_rows(out / "results.jsonl")
    assert len(rows) == 2 and {r["planner"] for r in rows} == {"constant"} and {r["bench_seed"] for r in rows} == {5}
    captured = capsys.readouterr()
    assert "constant: 2 episodes" in captured.out
    # standing still, the robot never reaches a goal 8 m away
    assert "success 0.0 [0.0, 65.8] %" in captured.out  # Wilson 0 of 2: 1.96^2 / (2 + 1.96^2) = 0.658
    assert cli.main(argv) == 0
    assert "2 already in" in capsys.readouterr().err
    assert runner.read_rows(out / "results.jsonl") == rows


def test_split_tune_runs_the_tuning_windows(tmp_path: Path, capsys) -> None:
    d = require_data_dir()
    out = tmp_path / "bench"
    assert cli.main(_one_episode(d, out, "--split", "tune", "--workers", "1")) == 0
    (row,) = runner.read_rows(out / "results.jsonl")
    assert row["split"] == "tune" and row["file"] in windows.TUNE_FILES
    assert "1 episodes (1 tune windows x 1 reps x 1 planners)" in capsys.readouterr().err


def test_split_tune_dense_runs_the_superposed_recording(tmp_path: Path, capsys) -> None:
    d = require_data_dir()
    out = tmp_path / "bench"
    assert cli.main(_one_episode(d, out, "--split", "tune-dense", "--workers", "1")) == 0
    (row,) = runner.read_rows(out / "results.jsonl")
    assert row["split"] == "tune-dense" and row["file"] == windows.DENSE_TUNE_RECORDING and row["status"] == "ok"


def test_results_of_another_bench_version_exit_2_before_any_episode(tmp_path: Path, capsys) -> None:
    d = require_data_dir()
    out = tmp_path / "bench"
    out.mkdir()
    (out / "results.jsonl").write_text(json.dumps({"bench_version": 2, "file": "x"}) + "\n")
    assert cli.main(_one_episode(d, out)) == 2
    assert "line 1 is a row of bench version 2" in capsys.readouterr().err
    assert (out / "results.jsonl").read_text().count("\n") == 1


@pytest.mark.parametrize(
    ("signum", "group", "ignored", "status"),
    [("SIGINT", True, False, 130), ("SIGTERM", False, False, 143), ("SIGINT", False, True, 130)],
)
def test_ctrl_c_stops_cleanly_keeping_every_finished_row(
    tmp_path: Path, signum: str, group: bool, ignored: bool, status: int
) -> None:
    # Ctrl-C reaches the bench and its workers together (the process group); SIGTERM, as a scheduler or
    # `kill` sends it, the bench alone; and a SIGINT the starting shell had set to be ignored (a script's
    # background job) still stops it
    import os
    import signal
    import subprocess
    import sys
    import time

    from tests.helpers import REPO

    d = require_data_dir()
    out = tmp_path / "bench"
    results = out / "results.jsonl"
    argv = [
        sys.executable,
        "-m",
        "twin.cli",
        "bench",
        "constant",
        "--windows",
        "8",
        "--reps",
        "2",
        "--workers",
        "2",
        "--no-progress",
        "--data-dir",
        str(d),
        "--out",
        str(out),
    ]
    # its own process group, as a terminal's Ctrl-C reaches the bench and its workers together
    bench = subprocess.Popen(
        argv,
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
        start_new_session=True,
        preexec_fn=(lambda: signal.signal(signal.SIGINT, signal.SIG_IGN)) if ignored else None,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not (results.exists() and results.read_bytes().count(b"\n") >= 2):
            time.sleep(0.05)
        if group:
            os.killpg(bench.pid, getattr(signal, signum))
        else:
            os.kill(bench.pid, getattr(signal, signum))
        _, err = bench.communicate(timeout=60)
    finally:
        if bench.poll() is None:
            os.killpg(bench.pid, signal.SIGKILL)
            bench.wait()
    assert bench.returncode == status
    kept = runner.read_rows(results)
    assert 2 <= len(kept) < 16 and results.read_bytes().endswith(b"\n")
    assert f"stopped: {len(kept)} of 16 episodes" in err.decode() and "Traceback" not in err.decode()


def test_an_unwritable_out_exits_2_before_any_episode(tmp_path: Path, capsys) -> None:
    d = require_data_dir()
    a_file = tmp_path / "file"
    a_file.write_text("x")
    for out, says in ((a_file, "is a file, not a folder"), (a_file / "o", "cannot create it")):
        assert cli.main(_one_episode(d, out)) == 2
        assert f"--out {out}: {says}" in capsys.readouterr().err


def test_video_worst_publishes_the_report_and_videos_after_a_complete_run(tmp_path: Path, monkeypatch) -> None:
    # the wiring: the GL backend is chosen first, and the report's one publishing path gets the rows,
    # K and the data directory (its rendering is tested in test_bench_report.py)
    from twin.bench import report

    d = require_data_dir()
    calls = {}
    monkeypatch.setattr(report, "video_options", lambda args: calls.setdefault("options", "opts"))
    monkeypatch.setattr(report, "publish", lambda *a: calls.setdefault("publish", a))
    out = tmp_path / "bench"
    assert cli.main(_one_episode(d, out, "--workers", "1", "--video-worst", "2")) == 0
    rows, folder, compare, source, k, data_dir, options = calls["publish"]
    assert len(rows) == 1 and folder == out.resolve() and compare and source == out.resolve() / "results.jsonl"
    assert (k, data_dir, options) == (2, d.resolve(), "opts")


def test_a_bad_video_worst_exits_2_before_any_episode(tmp_path: Path, capsys) -> None:
    d = require_data_dir()
    out = tmp_path / "bench"
    assert cli.main(_one_episode(d, out, "--video-worst", "-1")) == 2
    assert "--video-worst must be >= 0" in capsys.readouterr().err and not out.exists()
