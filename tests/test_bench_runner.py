"""The bench runner: one row per job, identical rows for any worker count or executor, resume without duplicates."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tests.helpers import REPO, require_data_dir
from twin import regress
from twin.bench import runner, summary, windows

# short episodes keep the pool test brief; dwa and constant plan in a few ms
TIMEOUT_S = 1.2
PLANNERS = [("dwa", {}), ("constant", {"v_mps": 0.5, "w_radps": 0.1})]


def _jobs(d: Path) -> list[runner.Job]:
    ws = windows.file_windows(d, "univ/test/students001.txt")
    chosen = (ws[0], next(w for w in ws if w.start_frame == 1000))  # the second overlaps at the start
    return runner.jobs(chosen, PLANNERS, seed=7, reps=2, timeout_s=TIMEOUT_S)


@pytest.fixture(scope="module")
def setup():
    d = require_data_dir()
    return d, _jobs(d)


def _sorted(rows):
    return sorted((runner.comparable(r) for r in rows), key=lambda r: runner.row_key(r))


def test_jobs_are_every_rep_window_and_planner(setup) -> None:
    _, jobs = setup
    assert len(jobs) == 2 * 2 * 2 and len({j.key for j in jobs}) == 8
    assert [(j.rep, j.window.start_frame, j.planner) for j in jobs[:4]] == [
        (0, 0, "dwa"),
        (0, 0, "constant"),
        (0, 1000, "dwa"),
        (0, 1000, "constant"),
    ]
    # one seed per (rep, window), shared by the planners; another repetition gets another one
    assert jobs[0].episode_seed == jobs[1].episode_seed != jobs[4].episode_seed
    again = runner.jobs([jobs[0].window], PLANNERS, seed=7, reps=2, timeout_s=TIMEOUT_S)
    assert [j.episode_seed for j in again] == [j.episode_seed for j in jobs if j.window == jobs[0].window]
    assert {j.split for j in jobs} == {"test"}  # the windows' files' split


def test_a_window_run_in_two_splits_has_two_rows_with_one_seed() -> None:
    # a ZARA window on an empty floor (tune) and among its obstacles (scenes): two episodes, two rows in
    # one results file, the same picked person and noise, so the pair compares the obstacles alone
    d = require_data_dir()
    w = windows.split_windows(d, "scenes")[-1]
    tune, among = (runner.jobs([w], [("constant", {})], seed=3, reps=1, split=s)[0] for s in ("tune", "scenes"))
    assert runner.jobs([w], [("constant", {})], seed=3, reps=1)[0] == tune
    assert tune.key != among.key and (tune.ped_id, tune.episode_seed) == (among.ped_id, among.episode_seed)


def test_pool_rows_equal_for_one_and_two_workers_and_resume_has_no_duplicates(setup, tmp_path: Path) -> None:
    d, jobs = setup
    one, two = tmp_path / "one.jsonl", tmp_path / "two.jsonl"
    assert runner.run(jobs, d, one, workers=1) == len(jobs)
    assert runner.run(jobs, d, two, workers=2) == len(jobs)
    rows1, rows2 = runner.read_rows(one), runner.read_rows(two)
    assert len(rows1) == len(rows2) == len(jobs)
    assert _sorted(rows1) == _sorted(rows2)
    assert {r["status"] for r in rows1} == {"ok"}
    assert all(r["fingerprint"] == regress.fingerprint() and r["git_revision"] and r["wall_s"] > 0 for r in rows1)
    # a finished bench runs nothing again
    assert runner.run(jobs, d, two, workers=2) == 0

    # a kill mid-write: three whole rows, then half of the fourth line
    lines = two.read_bytes().splitlines(keepends=True)
    killed = tmp_path / "killed.jsonl"
    killed.write_bytes(b"".join(lines[:3]) + lines[3][: len(lines[3]) // 2])
    assert len(runner.read_rows(killed)) == 3
    assert runner.run(jobs, d, killed, workers=2) == len(jobs) - 3
    text = killed.read_bytes()
    assert text.endswith(b"\n") and all(json.loads(line) for line in text.splitlines())
    resumed = runner.read_rows(killed)
    assert len(resumed) == len(jobs) and len({runner.row_key(r) for r in resumed}) == len(jobs)
    assert _sorted(resumed) == _sorted(rows1)


def test_an_overlapping_start_runs_and_with_tangible_people_is_its_own_status(setup) -> None:
    d, jobs = setup
    job = next(j for j in jobs if j.window.start_frame == 1000 and j.planner == "constant" and j.rep == 0)
    # rep 0 of seed 7 replaces ped 359 or 360, who walk 0.172 m apart at the takeover: not a collision at
    # t = 0 (the authors' rule), but the constant planner is still within 0.2 m at the next instant
    assert job.ped_id in (359, 360)
    row = runner.run_job(job, d)
    assert row["status"] == "ok" and row["coll21_instants"] and row["first_coll21_instants_s"] == 0.4
    assert row["bench_version"] == runner.BENCH_VERSION == 3
    tangible = runner.jobs(
        [job.window], [("constant", {"v_mps": 0.5, "w_radps": 0.1})], seed=7, reps=1, tangible=True, timeout_s=TIMEOUT_S
    )[0]
    row = runner.run_job(tangible, d)
    assert row["status"] == "cannot_start" and row["error"]["kind"] == "person_inside_robot"
    assert "success" not in row and row["tangible"]


def test_resume_after_sigkill_has_no_duplicates_and_no_lost_rows(setup, tmp_path: Path) -> None:
    d, jobs = setup
    path = tmp_path / "killed.jsonl"
    code = (
        "import sys; from pathlib import Path; from tests.test_bench_runner import _jobs; "
        "from twin.bench import runner; d = Path(sys.argv[1]); "
        "runner.run(_jobs(d), d, Path(sys.argv[2]), workers=1)"
    )
    bench = subprocess.Popen(
        [sys.executable, "-c", code, str(d), str(path)],
        cwd=REPO,
        start_new_session=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and bench.poll() is None:
            if path.exists() and path.read_bytes().count(b"\n") >= 2:
                break
            time.sleep(0.05)
        assert bench.poll() is None, "the bench finished before it could be killed"
    finally:
        os.killpg(bench.pid, signal.SIGKILL)  # the bench, its forkserver and its worker
        bench.wait()
    before = runner.read_rows(path)
    assert 2 <= len(before) < len(jobs)
    assert runner.run(jobs, d, path, workers=2) == len(jobs) - len(before)
    after = runner.read_rows(path)
    assert len(after) == len(jobs) and len({runner.row_key(r) for r in after}) == len(jobs)
    assert [runner.comparable(r) for r in after[: len(before)]] == [runner.comparable(r) for r in before]


def test_a_bad_line_inside_the_file_is_an_error_not_a_torn_one(tmp_path: Path) -> None:
    path = tmp_path / "r.jsonl"
    path.write_text('{"a": 1}\nnot json\n{"b": 2}\n')
    with pytest.raises(ValueError, match="line 2 is not a JSON row"):
        runner.read_rows(path)


def test_ray_rows_equal_the_pools(setup, tmp_path: Path) -> None:
    ray = pytest.importorskip("ray")
    d, jobs = setup
    pool, via_ray = tmp_path / "pool.jsonl", tmp_path / "ray.jsonl"
    runner.run(jobs[:4], d, pool, workers=2)
    ray.init(num_cpus=2, runtime_env=runner.ray_runtime_env(), include_dashboard=False, log_to_driver=False)
    try:
        assert runner.run(jobs[:4], d, via_ray, ray_address="auto") == 4
    finally:
        ray.shutdown()
    assert _sorted(runner.read_rows(via_ray)) == _sorted(runner.read_rows(pool))


def test_pool_workers_get_one_native_thread_and_the_user_keeps_their_setting(monkeypatch) -> None:
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.delenv("MKL_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    with runner._worker_thread_env():
        assert os.environ["OPENBLAS_NUM_THREADS"] == "1" and os.environ["MKL_NUM_THREADS"] == "1"
        assert os.environ["OMP_NUM_THREADS"] == "3"
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["OMP_NUM_THREADS"] == "3"


def test_a_worker_loads_torch_only_for_a_planner_that_needs_it_and_then_on_one_thread(setup) -> None:
    # a fresh process, as a pool worker is: a DWA job leaves torch unloaded (its import costs seconds
    # per worker); an MPPI job loads it, and the worker then runs it on one intra- and one inter-op thread
    d, _ = setup
    code = textwrap.dedent(
        f"""
        import dataclasses, sys
        from pathlib import Path
        from tests.test_bench_runner import _jobs
        from twin.bench import runner
        d = Path({str(d)!r})
        dwa = next(j for j in _jobs(d) if j.planner == "dwa")
        assert runner.run_job(dwa, d)["status"] == "ok"
        print("torch" in sys.modules)
        assert runner.run_job(dataclasses.replace(dwa, planner="mppi", params_json="{{}}"), d)["status"] == "ok"
        import torch
        print(torch.get_num_threads(), torch.get_num_interop_threads())
        """
    )
    env = {k: v for k, v in os.environ.items() if k not in runner.WORKER_THREAD_ENV}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=REPO, env=env, timeout=300)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["False", "1", "1"], r.stdout


def test_rows_of_another_bench_version_are_never_appended_to_or_pooled(setup, tmp_path: Path) -> None:
    d, jobs = setup
    old = tmp_path / "old.jsonl"
    assert runner.run(jobs[:2], d, old, workers=1) == 2
    rows = runner.read_rows(old)
    rows[0]["bench_version"] = 2
    old.write_text("".join(json.dumps(r) + "\n" for r in rows[:1]))
    says = r"old.jsonl: line 1 is a row of bench version 2, and this twin runs version 3"
    with pytest.raises(ValueError, match=says):
        runner.run(jobs, d, old, workers=1)
    assert len(runner.read_rows(old)) == 1  # nothing appended
    # a file an older twin wrote with both: read, and never pooled (the old rows' line says its version)
    fresh = dict(rows[0], bench_version=runner.BENCH_VERSION)
    old.write_text("".join(json.dumps(r) + "\n" for r in (rows[0], fresh)))
    lines = summary.summarize(runner.read_rows(old))
    h = rows[0]["params_sha256"][:8]
    assert sorted(lines) == [f"{rows[0]['planner']} {h}", f"{rows[0]['planner']} {h} [bench v2]"]
    assert [e["episodes"] for e in lines.values()] == [1, 1]
