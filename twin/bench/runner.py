"""Running the bench: episodes as independent jobs, one row each, streamed to a JSONL results file.

A job is (window, repetition, planner with its parameters) under one bench setting (seed, people
tangible or not, timeout). Everything an episode depends on is in the job, and its seeds come from
the job alone, so a row is the same whichever worker, process or machine runs it. Rows go to the
results file as they finish, one JSON object per line, flushed and fsynced each, so a killed bench
loses no finished row; a rerun reads the file back, drops a torn last line and runs only the jobs
that have no row yet.

The results file is appended to in place, not written to a temporary name: rows are the unit of
completeness, and a partial file is a valid, resumable one.

Executors: a local process pool (`workers` processes, forkserver start, torch on one thread each),
or Ray tasks (`ray_address`: "auto" or a cluster address; the optional `ray` extra).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import functools
import hashlib
import json
import multiprocessing
import os
import socket
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twin import provenance, regress
from twin.bench import episodes, metrics, worlds
from twin.bench.picks import REPETITIONS, pick
from twin.bench.windows import SPLITS, WINDOWS_VERSION, Window, split_of

# the rows' layout and the protocol of twin/bench; bump when either changes (2: split, pred_*; 3: the
# takeover instant is not a collision instant, as in the authors' code)
BENCH_VERSION = 3
WALL_CLOCK_FIELDS = (
    "wall_s",
    "setup_s",
    "run_s",
    "plan_ms_p50",
    "plan_ms_p90",
    "plan_ms_p99",
    "plan_ms_mean",
    "plan_ms_max",
)
CANNOT_START = ("person_inside_robot", "robot_inside_obstacle")  # failure kinds at t = 0: the window cannot start


def params_sha256(params: dict[str, Any]) -> str:
    """SHA-256 of the planner's parameters as canonical JSON (sorted keys): the row's parameter identity."""
    return hashlib.sha256(json.dumps(params, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


@dataclass(frozen=True)
class Job:
    """One episode of the bench; picklable, and all a worker needs besides the data directory."""

    window: Window
    rep: int
    ped_id: int
    planner: str
    params_json: str  # canonical JSON of the planner's parameters (a dict is not hashable)
    bench_seed: int
    episode_seed: int
    tangible: bool
    timeout_s: float
    split: str  # the window's split (`windows.SPLITS`): whether the episode replays the recording's obstacles

    @property
    def params(self) -> dict[str, Any]:
        return json.loads(self.params_json)

    @property
    def key(self) -> tuple[Any, ...]:
        """What identifies the job's row in a results file."""
        return row_key(
            {
                "file": self.window.file,
                "start_frame": self.window.start_frame,
                "rep": self.rep,
                "planner": self.planner,
                "params_sha256": params_sha256(self.params),
                "bench_seed": self.bench_seed,
                "tangible": self.tangible,
                "timeout_s": self.timeout_s,
                "split": self.split,
            }
        )


def row_key(row: dict[str, Any]) -> tuple[Any, ...]:
    # the split: a ZARA window is run on an empty floor in "tune" and among its obstacles in "scenes"
    return (
        row["split"],
        row["file"],
        row["start_frame"],
        row["rep"],
        row["planner"],
        row["params_sha256"],
        row["bench_seed"],
        row["tangible"],
        row["timeout_s"],
    )


def episode_seed(seed: int, rep: int, window: Window) -> int:
    """The episode's seed (lidar noise, planner sampling): from (seed, rep, window), the same for every planner,
    so planners meet the same noise on the same window and repetition."""
    key = np.random.SeedSequence(
        int(seed),
        spawn_key=(
            int(rep),
            int.from_bytes(hashlib.sha256(window.file.encode()).digest()[:8], "big"),
            window.start_frame,
            1,
        ),
    )
    return int(key.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))  # < 2**63, the schema's bound


def jobs(
    windows: Iterable[Window],
    planners: Iterable[tuple[str, dict[str, Any]]],
    *,
    seed: int,
    reps: int = REPETITIONS,
    tangible: bool = False,
    timeout_s: float = episodes.TIMEOUT_S,
    split: str | None = None,
) -> list[Job]:
    """Every (rep, window, planner) job, repetition-major (all windows of rep 0 first, for early looks).

    `split`: the windows' split (`windows.SPLITS`); None: each window's file's first (`split_of`), which
    for a ZARA window is "tune", not "scenes"."""
    windows, planners = tuple(windows), [(n, json.dumps(p, sort_keys=True)) for n, p in planners]
    return [
        Job(
            w,
            rep,
            pick(w, seed, rep),
            name,
            params,
            int(seed),
            episode_seed(seed, rep, w),
            bool(tangible),
            float(timeout_s),
            split or split_of(w.file),
        )
        for rep in range(int(reps))
        for w in windows
        for name, params in planners
    ]


@functools.lru_cache(maxsize=1)
def _software() -> dict[str, Any]:
    # once per worker: what produced the rows (the regression suite's fingerprint) and from which checkout
    return {"fingerprint": regress.fingerprint(), "git_revision": provenance.git_revision()}


@functools.lru_cache(maxsize=1)
def _worlds() -> worlds.WorldCache:
    return worlds.WorldCache()  # one per worker process, reused across its episodes


def run_job(job: Job, data_dir: Path) -> dict[str, Any]:
    """Build and run one episode; returns its row (a window that cannot start is a row with that status)."""
    t0 = time.perf_counter()
    w = job.window
    row: dict[str, Any] = {
        "bench_version": BENCH_VERSION,
        "windows_version": WINDOWS_VERSION,
        "split": job.split,
        "file": w.file,
        "start_frame": w.start_frame,
        "rep": job.rep,
        "ped_id": job.ped_id,
        "planner": job.planner,
        "params_sha256": params_sha256(job.params),
        "params": job.params,
        "bench_seed": job.bench_seed,
        "seed": job.episode_seed,
        "tangible": job.tangible,
        "timeout_s": job.timeout_s,
    }
    try:
        be = episodes.build(
            w,
            job.ped_id,
            job.planner,
            job.params,
            tangible=job.tangible,
            seed=job.episode_seed,
            data_dir=data_dir,
            timeout_s=job.timeout_s,
            scenes=SPLITS[job.split].scenes,
            world_factory=_worlds(),
        )
    except episodes.GoalInObstacle as e:  # the person's goal lies within the robot's clearance of an obstacle
        be = None
        error = {
            "kind": "goal_in_obstacle",
            "t_s": 0.0,
            "step": 0,
            "message": str(e),
            "fix": "none: the recorded person's goal is out of the robot's reach there; the pick is left out",
        }
        row.update({"status": "cannot_start", "error": error})
    t1 = t2 = time.perf_counter()
    if be is not None:
        _torch_one_thread()
        t1 = time.perf_counter()
        record = metrics.Recorder()
        result = be.episode.run(step_observers=(record,))
        t2 = time.perf_counter()
        error = result.metrics["error"]
        if error is not None and error.get("kind") in CANNOT_START and error.get("step") == 0:
            row.update({"status": "cannot_start", "error": error})
        else:
            row["status"] = "ok" if result.metrics["termination"] != "physics_error" else "physics_error"
            row["error"] = error
            row.update(
                metrics.episode_metrics(result, record, be.takeover.goal_xy, be.takeover.person_path_m, job.timeout_s)
            )
    row.update(_software())
    row.update({"setup_s": t1 - t0, "run_s": t2 - t1, "wall_s": time.perf_counter() - t0})
    return row


# ---- the results file ----


def read_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of a results file; a torn last line (a write cut off by a kill) is left out."""
    if not path.exists():
        return []
    rows, _ = _scan(path)
    return rows


def check_version(rows: list[dict[str, Any]], path: Path) -> None:
    """ValueError unless every row is of this BENCH_VERSION: a bench never appends rows of one protocol
    to those of another (its resumed jobs would keep the old rule)."""
    for i, row in enumerate(rows, start=1):
        if row.get("bench_version") != BENCH_VERSION:
            raise ValueError(
                f"{path}: line {i} is a row of bench version {row.get('bench_version')}, and this twin runs "
                f"version {BENCH_VERSION} (BENCH_VERSION in twin/bench/runner.py says what changed); "
                "write to another --out"
            )


def _scan(path: Path) -> tuple[list[dict[str, Any]], int]:
    """(rows, length in bytes of the complete lines that hold them)."""
    data = path.read_bytes()
    rows, good = [], 0
    for line in data.splitlines(keepends=True):
        if not line.endswith(b"\n"):
            break  # the last write did not finish
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if good + len(line) == len(data):
                break  # cut off before its newline landed
            raise ValueError(
                f"{path}: line {len(rows) + 1} is not a JSON row; the file is not a bench results file, or was edited"
            ) from None
        good += len(line)
    return rows, good


class ResultsFile:
    """Appends rows, one fsynced line each (streamed, not renamed: a killed bench keeps every finished
    row and resumes from them). Opening it lists the rows there; the first write drops a torn last
    line and creates the file, so a bench that runs nothing (e.g. Ray unreachable) writes nothing."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        rows, self._good = _scan(self.path) if self.path.exists() else ([], 0)
        check_version(rows, self.path)
        self._f: Any = None
        self.done = {row_key(r) for r in rows}

    def write(self, row: dict[str, Any]) -> bool:
        """Append `row` unless its job already has one; returns whether it was written."""
        key = row_key(row)
        if key in self.done:
            return False
        if self._f is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "ab")
            self._f.truncate(self._good)  # a torn line is dropped; its job runs again
        self._f.write(json.dumps(row, sort_keys=True, allow_nan=False).encode() + b"\n")
        self._f.flush()
        os.fsync(self._f.fileno())
        self.done.add(key)
        return True

    def close(self) -> None:
        if self._f is not None:
            self._f.close()

    def __enter__(self) -> ResultsFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---- executors ----


_torch_configured = False


def _torch_one_thread() -> None:
    # one torch thread per worker: the workers are the parallelism, and torch's own pool would
    # oversubscribe the cores. Set where a planner has loaded torch (after its episode is built,
    # before it plans), so a DWA worker never pays torch's import; once per process (Ray reuses its
    # workers; torch refuses a second interop setting).
    global _torch_configured
    torch = sys.modules.get("torch")
    if torch is None or _torch_configured:
        return
    _torch_configured = True
    torch.set_num_threads(1)
    try:
        torch.set_num_interop_threads(1)
    except RuntimeError:  # inter-op work already started (no built-in planner does so while it is built)
        pass


# One thread per worker for the native libraries too: DWA's numpy (OpenBLAS) otherwise spreads over
# every core beside the other workers. The libraries read these when loaded, so they are in the
# environment while the pool starts its forkserver (whose children inherit them; a forkserver this
# process started earlier keeps its own); a value the user set is kept.
WORKER_THREAD_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


@contextlib.contextmanager
def _worker_thread_env() -> Iterator[None]:
    added = [name for name in WORKER_THREAD_ENV if name not in os.environ]
    os.environ.update({name: WORKER_THREAD_ENV[name] for name in added})
    try:
        yield
    finally:
        for name in added:
            os.environ.pop(name, None)


def _pool(jobs: list[Job], data_dir: Path, workers: int) -> Iterator[dict[str, Any]]:
    with _worker_thread_env():
        yield from _pool_rows(jobs, data_dir, workers)


def _pool_rows(jobs: list[Job], data_dir: Path, workers: int) -> Iterator[dict[str, Any]]:
    ctx = multiprocessing.get_context("forkserver")
    with cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = [pool.submit(run_job, job, data_dir) for job in jobs]
        try:
            for future in cf.as_completed(futures):
                yield future.result()
        finally:
            for future in futures:  # Ctrl-C or an error: what has not started does not start
                future.cancel()


class ExecutorError(RuntimeError):
    """The executor cannot run at all (Ray missing or its cluster unreachable); nothing was run."""


def _ray(jobs: list[Job], data_dir: Path, address: str) -> Iterator[dict[str, Any]]:
    try:
        import ray
    except ImportError:
        raise ExecutorError("--ray needs the ray extra: pip install -e '.[ray]'") from None
    started = not ray.is_initialized()
    if started:
        _reachable(address)
        try:
            ray.init(address=address, runtime_env=ray_runtime_env(), log_to_driver=False)
        except (ConnectionError, ValueError, RuntimeError) as e:
            raise ExecutorError(f"--ray {address}: cannot connect to a Ray cluster ({e})") from None
    remote = ray.remote(num_cpus=1)(_ray_job)
    pending = [remote.remote(job, str(data_dir)) for job in jobs]
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            yield ray.get(done[0])
    finally:
        for ref in pending:
            ray.cancel(ref)
        if started:
            ray.shutdown()


def _reachable(address: str, timeout_s: float = 5.0) -> None:
    """Fail fast on a host:port nobody listens on: ray.init waits minutes for such a cluster."""
    host, sep, port = address.removeprefix("ray://").rpartition(":")
    if not sep or not port.isdigit():
        return  # "auto" and other forms are Ray's to resolve
    try:
        socket.create_connection((host, int(port)), timeout=timeout_s).close()
    except OSError as e:
        raise ExecutorError(f"--ray {address}: cannot connect to a Ray cluster ({e})") from None


def ray_runtime_env() -> dict[str, Any]:
    """What Ray's workers need: this checkout on their path and torch on one thread, as in the pool."""
    repo = str(Path(__file__).resolve().parents[2])
    return {"env_vars": {"PYTHONPATH": repo, **WORKER_THREAD_ENV}}


def _ray_job(job: Job, data_dir: str) -> dict[str, Any]:
    return run_job(job, Path(data_dir))


def run(
    jobs: list[Job],
    data_dir: Path,
    results: Path,
    *,
    workers: int | None = None,
    ray_address: str | None = None,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> int:
    """Run the jobs that have no row in `results` yet, appending a row per finished episode.

    `workers`: pool processes (default one per core); `ray_address`: run as Ray tasks instead. `on_row` is
    called with every new row (progress). Returns the number of rows written.
    """
    with ResultsFile(results) as out:
        todo = [j for j in jobs if j.key not in out.done]
        if not todo:
            return 0
        if ray_address is not None:
            rows = _ray(todo, data_dir, ray_address)
        else:
            rows = _pool(todo, data_dir, workers or os.cpu_count() or 1)
        written = 0
        for row in rows:
            if out.write(row):
                written += 1
                if on_row is not None:
                    on_row(row)
        return written


def comparable(row: dict[str, Any]) -> dict[str, Any]:
    """The row without its wall-clock fields: what must be identical for any executor and worker count."""
    return {k: v for k, v in row.items() if k not in WALL_CLOCK_FIELDS}
