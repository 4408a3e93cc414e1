"""`twin bench`: the paper's UNIV benchmark for one or more planners, resumable, on every core or on Ray.

    twin bench [PLANNER ... | --file BENCH.yaml] [--split test|tune|tune-dense|scenes] [--reps 10] [--windows N|all]
               [--seed S] [--workers N] [--ray ADDRESS|auto] [--out DIR] [--tangible] [--video-worst K] [--data-dir DIR]
               [--no-progress] [--schema]

`--split tune` runs the same protocol on the recordings planners may be tuned on (ZARA, uni_examples;
`twin.bench.windows.SPLITS`), never on the paper's test windows; `--split tune-dense` on those
recordings replayed together, a crowd nearer the test's density. `--split scenes` runs it on ETH, HOTEL
and ZARA 01-02 among the static obstacles `twin.scenes` rebuilds for them (the walls, the tram stop,
the shop fronts and the parked car), where the other splits replay empty floors as the paper does.

Rows go to DIR/results.jsonl (default renders/bench), one per episode; rerunning the same command
resumes, running only the episodes without a row. Exit status 0 when every episode has its row,
2 for bad input (nothing run), 130 when Ctrl-C (SIGINT) stopped it, 143 for SIGTERM (a cluster's
scheduler, `timeout`, `kill`); the finished rows are kept either way. The signals are caught even
where the shell started the bench with SIGINT ignored (a background job of a script).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from planner import atomic

EXIT_OK, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 2, 130
REPO = Path(__file__).resolve().parents[2]
DEFAULT_PLANNERS = ("mppi",)
SPLIT_NAMES = (
    "test",
    "tune",
    "tune-dense",
    "scenes",
)  # twin.bench.windows.SPLITS' keys (a test holds them equal; this module stays light)


def add_parser(sub: Any) -> None:
    """Register `bench` on the `twin` command's subparsers."""
    p = sub.add_parser(
        "bench",
        help="the paper's UNIV benchmark (412 windows x 10 picks) for some planners "
        "('twin bench report RESULTS': its table and plots)",
    )
    p.add_argument(
        "planners",
        nargs="*",
        metavar="PLANNER",
        help=f"registered planners (default: {' '.join(DEFAULT_PLANNERS)}; twin planners lists them)",
    )
    p.add_argument(
        "--file",
        type=Path,
        default=None,
        metavar="BENCH.yaml",
        help="a bench file: planners with parameters, and defaults for the flags below",
    )
    p.add_argument("--schema", action="store_true", help="print the JSON Schema of bench files and exit")
    p.add_argument(
        "--split",
        choices=SPLIT_NAMES,
        default=None,
        help="the paper's 412 UNIV test windows, the tuning windows (ZARA, uni_examples), those superposed, or "
        "ETH/HOTEL/ZARA among their real obstacles [test]",
    )
    p.add_argument("--reps", type=int, default=None, help="repetitions: seeded picks of the replaced person [10]")
    p.add_argument("--windows", default=None, metavar="N|all", help="a seeded subset of N windows (quick looks) [all]")
    p.add_argument("--seed", type=int, default=None, help="seeds the picks, the subset and every episode [0]")
    p.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per core)")
    p.add_argument("--ray", default=None, metavar="ADDRESS|auto", help="run the episodes as Ray tasks instead")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: renders/bench)")
    p.add_argument("--tangible", action="store_true", help="people push the robot (default: intangible, as the paper)")
    p.add_argument("--data-dir", type=Path, default=None, help="ETH/UCY data directory (default: $TWIN_DATA)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--video-worst",
        type=int,
        default=0,
        metavar="K",
        help="when every episode has its row: the report (twin bench report) and each planner's K worst "
        "episodes as videos, in --out",
    )


def subset(windows: tuple, count: str, seed: int) -> tuple:
    """All windows, or `count` of them drawn with `seed` (kept in list order); ValueError for a bad count."""
    if count == "all":
        return windows
    if not count.isdigit() or not 1 <= int(count) <= len(windows):
        raise ValueError(f"--windows must be 'all' or a whole number in [1, {len(windows)}], got {count!r}")
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(0x5B5E7,)))
    chosen = np.sort(rng.choice(len(windows), size=int(count), replace=False))
    return tuple(windows[i] for i in chosen)


def _settings(args: argparse.Namespace) -> None:
    """Fill args' planners (name, params), reps, windows, seed and tangible: a flag wins over the bench file,
    which wins over the defaults. Raises ValueError (a flag) or BenchFileError (the file's lines)."""
    from planner import registry
    from twin.bench import benchfile

    bench = benchfile.load(args.file) if args.file is not None else None
    if bench is not None and args.planners:
        raise ValueError("give planners on the command line or in --file, not both")
    if bench is not None:
        args.planners = [(p.name, dict(p.params)) for p in bench.planners]
    else:
        names = list(args.planners) or list(DEFAULT_PLANNERS)
        known = registry.names()
        unknown = [p for p in names if p not in known]
        if unknown:
            raise ValueError(f"unknown planner {', '.join(unknown)}; registered: {', '.join(known)}")
        args.planners = [(name, {}) for name in names]
    for key, default in (("split", "test"), ("reps", 10), ("windows", "all"), ("seed", 0)):
        if getattr(args, key) is None:
            setattr(args, key, getattr(bench, key) if bench is not None else default)
    args.windows = str(args.windows)
    args.tangible = args.tangible or (bench is not None and bench.tangible)


def _inputs(args: argparse.Namespace) -> Path:
    """The data directory, with args' settings resolved (`_settings`); ValueError naming the flag."""
    from twin import scenario as scenario_mod

    _settings(args)
    for flag, value, low in (("--reps", args.reps, 1), ("--seed", args.seed, 0), ("--workers", args.workers, 1)):
        if value is not None and value < low:
            raise ValueError(f"{flag} must be >= {low}, got {value}")
    if args.ray is not None and args.workers is not None:
        raise ValueError("give --workers or --ray, not both (Ray decides its own workers)")
    given = scenario_mod.data_dir_of(args.data_dir)
    if given is None:
        raise ValueError(
            "the bench replays ETH/UCY recordings from their data directory; pass --data-dir DIR or set TWIN_DATA=DIR"
        )
    try:
        scenario_mod.check_data_dir(given.resolve())
    except scenario_mod.DataDirError as e:
        raise ValueError(str(e)) from None
    return given.resolve()


def main(args: argparse.Namespace) -> int:
    """Run the bench the arguments describe; prints a summary per planner."""
    import json

    from twin.bench import benchfile, runner, summary, windows
    from twin.people import DatasetError

    if args.schema:
        print(json.dumps(benchfile.json_schema(), indent=2))
        return EXIT_OK
    video = None
    if args.video_worst:  # the GL backend is chosen before the episodes import mujoco
        from twin.bench import report

        try:
            video = report.video_options(args)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return EXIT_BAD_INPUT
    try:
        data_dir = _inputs(args)
        chosen = subset(windows.split_windows(data_dir, args.split), args.windows, args.seed)
    except (ValueError, DatasetError) as e:  # BenchFileError is a ValueError
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    planners = args.planners
    out = (args.out or REPO / "renders" / "bench").resolve()
    results = out / "results.jsonl"
    try:  # before any episode runs
        atomic.check_writable(out, "--out" if args.out is not None else "output folder", folder=True)
        atomic.check_writable(results, "--out")
    except atomic.OutputPathError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    jobs = runner.jobs(chosen, planners, seed=args.seed, reps=args.reps, tangible=args.tangible, split=args.split)
    try:
        existing = runner.read_rows(results)
        runner.check_version(existing, results)
        done = {runner.row_key(r) for r in existing}
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    todo = sum(j.key not in done for j in jobs)
    print(
        f"{len(jobs)} episodes ({len(chosen)} {args.split} windows x {args.reps} reps x {len(planners)} planners), "
        f"{len(jobs) - todo} already in {results}",
        file=sys.stderr,
    )
    from twin import interrupts

    status = EXIT_OK
    with _Progress(todo, disable=args.no_progress) as progress:
        try:
            with interrupts.raised():
                runner.run(jobs, data_dir, results, workers=args.workers, ray_address=args.ray, on_row=progress.row)
        except interrupts.Interrupted as e:
            status = e.exit_status
        except KeyboardInterrupt:  # a worker's own Ctrl-C (the terminal's reaches the whole group)
            status = EXIT_INTERRUPTED
        except runner.ExecutorError as e:
            print(f"error: {e}", file=sys.stderr)
            return EXIT_BAD_INPUT
    keys = {j.key for j in jobs}
    rows = [r for r in runner.read_rows(results) if runner.row_key(r) in keys]
    if status != EXIT_OK:
        print(
            f"stopped: {len(rows)} of {len(jobs)} episodes in {results}; rerun the command to resume", file=sys.stderr
        )
    for line in summary.lines(summary.summarize(rows)):
        print(line)
    if video is not None and status == EXIT_OK:
        from twin.bench import report

        report.publish(rows, out, True, results, args.video_worst, data_dir, video)
    return status


class _Progress:
    """A tqdm bar over the episodes to run, with the running success rate (the paper's)."""

    def __init__(self, total: int, disable: bool) -> None:
        from tqdm import tqdm

        self._bar = tqdm(
            total=total, unit="episode", desc="bench", file=sys.stderr, dynamic_ncols=True, disable=disable
        )
        self._ran = self._ok = 0

    def row(self, row: dict[str, Any]) -> None:
        if row["status"] == "ok":
            self._ran += 1
            self._ok += bool(row["success"])
        self._bar.set_postfix_str(f"success {100 * self._ok / max(self._ran, 1):.1f} %", refresh=False)
        self._bar.update(1)

    def __enter__(self) -> _Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self._bar.close()
