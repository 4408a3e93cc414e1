"""The `twin` command: run scenarios, render videos, check them, print the schema, list planners.

Exit status: 0 when the episode ran (whether or not the robot reached its goal), 1 when the
simulation failed (physics_error), 2 for bad input (scenario, command-line overrides, dataset, data
directory, output paths, video flags, a log that cannot be read, no working OpenGL backend for a
video), with nothing written; 130 / 143 when SIGINT / SIGTERM stopped the run (run.mcap is still
finished, holding the episode so far; metrics.json is not written).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import sys
from pathlib import Path

# numpy's OpenBLAS starts a thread per core, and on the twin's small arrays (DWA's windows, the lidar,
# the replay) a second thread only spins: a 10 s UNIV DWA run used twice the CPU time for a slower
# wall clock (issue 14). One thread unless the user says otherwise, set before anything imports
# numpy; the library itself leaves it alone (bench workers set their own, `twin.bench.runner`).
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from planner import atomic
from planner.atomic import OutputPathError
from twin import outputs
from twin import scenario as scenario_mod

EXIT_OK, EXIT_SIM_FAILED, EXIT_BAD_INPUT = 0, 1, 2
RUN_OUTPUTS = ("metrics.json", "scenario.resolved.yaml", "run.mcap", "video.mp4")  # what `twin run` may write
REPO = Path(__file__).resolve().parent.parent


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="twin", description="LoCoBot crowd-navigation digital twin")
    sub = parser.add_subparsers(dest="command", required=True)

    run_p = sub.add_parser("run", help="run one scenario end to end")
    run_p.add_argument("scenario", type=Path)
    run_p.add_argument("--seed", type=int, default=None, help="override the scenario's seed")
    run_p.add_argument(
        "--planner",
        default=None,
        metavar="NAME",
        help="run this planner with its default parameters instead of the scenario's planner",
    )
    run_p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="output folder (default: outputs.dir, relative to the scenario file, or renders/<name>)",
    )
    run_p.add_argument("--data-dir", type=Path, default=None, help="ETH/UCY data directory (default: $TWIN_DATA)")
    run_p.add_argument("--no-progress", action="store_true", help="no progress bar")
    run_p.add_argument("--no-log", action="store_true", help="do not record run.mcap (the MCAP log)")
    run_p.add_argument("--video", action="store_true", help="also render video.mp4 (H.264) into the output folder")
    _add_video_args(run_p)

    render_p = sub.add_parser("render", help="re-render a run's MCAP log into an MP4 (no planner, no dataset)")
    render_p.add_argument("log", type=Path, help="a run.mcap written by twin run")
    render_p.add_argument("-o", "--output", type=Path, default=None, help="the MP4 to write (default: LOG with .mp4)")
    render_p.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_video_args(render_p)

    check_p = sub.add_parser("check", help="validate scenario files without simulating")
    check_p.add_argument("scenarios", type=Path, nargs="+")
    check_p.add_argument(
        "--data-dir", type=Path, default=None, help="ETH/UCY data directory for people files (default: $TWIN_DATA)"
    )

    sub.add_parser("schema", help="print the JSON Schema of scenario files")

    data_p = sub.add_parser("data", help="the ETH/UCY data directory")
    data_sub = data_p.add_subparsers(dest="data_command", required=True)
    fetch_p = data_sub.add_parser(
        "fetch", help="download the 98 ETH/UCY benchmark files, checked against their SHA-256"
    )
    fetch_p.add_argument(
        "--dir",
        type=Path,
        default=None,
        help="where to put them (default: $TWIN_DATA, else data/eth_ucy in the repository)",
    )
    fetch_p.add_argument(
        "--base-url", default=None, help="a mirror holding the same files (default: the pinned source)"
    )
    fetch_p.add_argument("--no-progress", action="store_true", help="no progress bar")
    sub.add_parser("planners", help="list the registered planners")

    map_p = sub.add_parser("map", help="occupancy maps in the ROS map_server format")
    map_sub = map_p.add_subparsers(dest="map_command", required=True)
    export_p = map_sub.add_parser(
        "export", help="write a scenario's static world as map.yaml + map.pgm, as Nav2's map_server loads it"
    )
    export_p.add_argument("scenario", type=Path)
    export_p.add_argument("-o", "--output", type=Path, required=True, help="the map's YAML (the PGM goes beside it)")
    export_p.add_argument(
        "--data-dir", type=Path, default=None, help="ETH/UCY data directory for a scene (default: $TWIN_DATA)"
    )

    regress_p = sub.add_parser("regress", help="run the physics regression suite against its golden results")
    regress_p.add_argument("suite", type=Path, nargs="?", default=REPO / "scenarios" / "regression")
    regress_p.add_argument(
        "--bless",
        action="store_true",
        help="add (or replace) this machine's fingerprint class in the goldens; other classes are kept",
    )
    regress_p.add_argument("--golden-dir", type=Path, default=REPO / "tests" / "golden")
    regress_p.add_argument("--data-dir", type=Path, default=None, help="ETH/UCY data directory (default: $TWIN_DATA)")

    train_p = sub.add_parser(
        "train",
        help="train a human-motion model (NAR or NIAR) on ETH/UCY, leaving univ out, or an RL baseline "
        "(td3 online in twin.gym, td3-bc and cql offline from the recorded people; needs the rl extra)",
    )
    train_p.add_argument("model", choices=("nar", "niar", *RL_MODELS))
    train_p.add_argument("--data-dir", type=Path, default=None, help="ETH/UCY data directory (default: $TWIN_DATA)")
    train_p.add_argument(
        "--steps",
        type=int,
        default=None,
        help="optimiser steps (default: the model's, planner.models.train.MODEL_DEFAULTS; RL: environment or "
        "update steps, twin.rl.train.DEFAULTS)",
    )
    train_p.add_argument("--seed", type=int, default=0)
    train_p.add_argument(
        "--out",
        type=Path,
        default=None,
        help="weights file (default: renders/train/<model>.pt; the shipped weights are "
        "planner/weights/<model>.pt, overwritten only when named here)",
    )
    train_p.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        help="checkpoint rewritten during training (default: renders/train/<model>.ckpt; for td3, td3-bc "
        "and cql a folder, default renders/train/<model>/: last.pt, best.pt, the library's state, eval.jsonl)",
    )
    train_p.add_argument("--resume", action="store_true", help="continue the run saved in --checkpoint")
    train_p.add_argument("--no-progress", action="store_true", help="no progress bar")
    train_p.add_argument(
        "--batch", type=int, default=None, help="windows per step (default: 256; RL: transitions, rl.train.DEFAULTS)"
    )
    train_p.add_argument(
        "--eval-every",
        type=int,
        default=None,
        help="steps between validations and checkpoints (default: 250; RL: twin.rl.train.DEFAULTS)",
    )
    train_p.add_argument(
        "--init",
        type=Path,
        default=None,
        help="td3: start from a td3-bc run's checkpoint folder (its library.d3: actor and critics), as the "
        "authors pretrained their TD3",
    )
    train_p.add_argument(
        "--goal-noise",
        type=float,
        default=None,
        help="std (m) of noise on training goals (default: the model's, as --steps)",
    )
    train_p.add_argument(
        "--ml-weight",
        type=float,
        default=None,
        help="weight of the most-likely trajectory's ADE in the loss (default: the model's, as --steps)",
    )
    train_p.add_argument(
        "--tracked-velocity",
        action="store_true",
        help="NIAR: also read the people's tracked velocities, trained on windows at every 0.1 s phase "
        "of the 0.4 s step (planner.models.data)",
    )
    train_p.add_argument(
        "--max-windows",
        type=int,
        default=None,
        help="train and validate on a seeded subset of at most this many windows (smoke runs)",
    )

    eval_p = sub.add_parser("eval-predictor", help="ADE/FDE/NLL of CV, NAR and NIAR on the univ test split")
    eval_p.add_argument("--data-dir", type=Path, default=None, help="ETH/UCY data directory (default: $TWIN_DATA)")
    eval_p.add_argument("--out", type=Path, default=None, help="also write the Markdown table here")
    eval_p.add_argument("--samples", type=int, default=20, help="N of best-of-N ADE/FDE")
    eval_p.add_argument(
        "--goal-samples", type=int, default=20, help="goal-free NIAR samples per person in ComputeHumanGoals"
    )
    eval_p.add_argument("--nar", type=Path, default=REPO / "planner" / "weights" / "nar.pt")
    eval_p.add_argument("--niar", type=Path, default=REPO / "planner" / "weights" / "niar.pt")
    eval_p.add_argument("--seed", type=int, default=0)
    eval_p.add_argument(
        "--max-windows", type=int, default=None, help="evaluate a seeded subset of at most this many test windows"
    )
    eval_p.add_argument(
        "--no-oracle", action="store_true", help="leave out the oracle rows (recorded end point as goal)"
    )
    eval_p.add_argument("--no-progress", action="store_true", help="no progress bar")

    from twin.bench import command as bench_command

    bench_command.add_parser(sub)

    given = list(sys.argv[1:] if argv is None else argv)
    if given[:2] == ["bench", "report"]:  # its own flags; "report" is no planner name
        from twin.bench import report

        return report.main(given[2:])
    args = parser.parse_args(argv)
    args.argv = given
    try:
        return _dispatch(args)
    except BrokenPipeError:
        # the reader went away (`twin schema | head`): as the Python docs advise, point stdout at
        # devnull so that the interpreter's final flush does not fail again, and exit quietly
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 1  # what Python itself exits with on EPIPE


def _dispatch(args: argparse.Namespace) -> int:
    if args.command == "bench":
        from twin.bench import command as bench_command

        return bench_command.main(args)
    if args.command == "train":
        return _train(args)
    if args.command == "eval-predictor":
        return _eval_predictor(args)
    if args.command == "data":
        return _data_fetch(args)
    if args.command == "schema":
        print(json.dumps(scenario_mod.json_schema(), indent=2))
        return EXIT_OK
    if args.command == "planners":
        from planner import registry

        print("\n".join(registry.names()))
        return EXIT_OK
    if args.command == "check":
        return _check(args.scenarios, scenario_mod.data_dir_of(args.data_dir))
    if args.command == "map":
        return _map_export(args)
    if args.command == "render":
        return _render(args)
    if args.command == "regress":
        from twin import regress

        return regress.run_suite(args.suite, args.golden_dir, scenario_mod.data_dir_of(args.data_dir), args.bless, REPO)
    return _run(args)


def _map_export(args: argparse.Namespace) -> int:
    """`twin map export`: the scenario's static map (its obstacles, maps and scene resolved) as map_server files."""
    from twin import rosmap, scenes, staticmap

    try:
        sc, resolved = scenario_mod.load(args.scenario)
        sc = scenes.resolve(sc, resolved, scenario_mod.data_dir_of(args.data_dir))
        grid = staticmap.from_scenario(sc)
        if grid is None:
            print(f"{args.scenario}: no obstacles, so no map to export", file=sys.stderr)
            return EXIT_BAD_INPUT
        out = Path(args.output)
        if out.suffix.lower() not in (".yaml", ".yml"):
            print(f"{out}: the map's file is YAML (map.yaml); its image is written beside it", file=sys.stderr)
            return EXIT_BAD_INPUT
        _check_out_dir(out.parent if str(out.parent) else Path("."), "-o", [out.name, out.with_suffix(".pgm").name])
        yaml_path, image = rosmap.write(out, grid)
    except (scenario_mod.ScenarioError, scenario_mod.DataDirError, OutputPathError) as e:
        print(e, file=sys.stderr)
        return EXIT_BAD_INPUT
    except scenario_mod.FieldError as e:
        print(f"{scenario_mod.locate(resolved, e.field)}: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    rows, cols = grid.occupied.shape
    print(f"wrote {yaml_path} and {image}: {cols} x {rows} cells of {grid.resolution_m:g} m")
    return EXIT_OK


def _check(paths: list[Path], data_dir: Path | None) -> int:
    """Everything `twin run` finds wrong before it simulates: the schema, the planner's parameter
    objects (planner.registry.check: for the built-in planners without importing any planner
    module, so without torch), the static map's size, the people file and the scene's obstacles
    against the scenario. Without a data directory a dataset's people and a scene are not checked, and
    the line says so."""
    from twin import people, planners, scenes, staticmap

    status = EXIT_OK
    for path in paths:
        try:
            sc, resolved = scenario_mod.load(path)
            planners.check(sc)
            uses = {"people.dataset": sc.people is not None and sc.people.dataset is not None, "scene": sc.scene}
            needs_data = [field for field, used in uses.items() if used]
            note = ""
            if needs_data and data_dir is None:
                unchecked = " and ".join(needs_data)
                note = f" ({unchecked} not checked: no data directory; pass --data-dir DIR or set TWIN_DATA)"
                sc = scenes.resolve(sc.model_copy(update={"scene": None}), resolved, None)
                staticmap.from_scenario(sc)
                if sc.people is not None and sc.people.dataset is None:  # a file of one's own: checked all the same
                    people.replay_of(sc, resolved, None)
            else:
                sc = scenes.resolve(sc, resolved, data_dir)
                staticmap.from_scenario(sc)
                people.replay_of(sc, resolved, data_dir)
            print(f"{path}: ok{note}")
        except (scenario_mod.ScenarioError, scenario_mod.DataDirError, people.DatasetError) as e:
            print(e, file=sys.stderr)
            status = EXIT_BAD_INPUT
        except scenario_mod.FieldError as e:
            print(f"{scenario_mod.locate(resolved, e.field)}: {e}", file=sys.stderr)
            status = EXIT_BAD_INPUT
    return status


def _data_fetch(args: argparse.Namespace) -> int:
    from twin import fetch

    dest = (args.dir or scenario_mod.data_dir_of(None) or REPO / "data" / "eth_ucy").resolve()
    files = fetch.manifest()
    try:
        with _step_progress(len(files), "fetch", not args.no_progress) as bar:
            done = [0]

            def one(path: str) -> None:
                done[0] += 1
                bar(done[0])

            report = fetch.fetch(dest, fetch.BASE_URL if args.base_url is None else args.base_url, progress=one)
    except (fetch.FetchError, OutputPathError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as e:
        print(f"error: {_os_error(e, dest)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(
        f"{dest}: {len(report.fetched)} files fetched, {len(report.kept)} already there, all {len(files)} "
        f"checked against their SHA-256; use it with --data-dir {dest} or export TWIN_DATA={dest}"
    )
    return EXIT_OK


def _run(args: argparse.Namespace) -> int:
    # everything that can be wrong with the input is found before anything is simulated or written
    try:
        video_options = _video_options(args, live=True)  # before mujoco is imported: it fixes the GL backend
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    from twin import episode, people

    overrides = {}  # set through the schema, so that they meet the same bounds as the file's values
    if args.seed is not None:
        overrides["--seed"] = (("seed",), args.seed)
    if args.planner is not None:
        overrides["--planner"] = (("planner",), {"name": args.planner})
    try:
        sc, path = scenario_mod.load(args.scenario, overrides)
        out = args.out if args.out is not None else scenario_mod.output_dir(sc, path, REPO)
        option = "--out" if args.out is not None else "outputs.dir" if sc.outputs.dir is not None else "output folder"
        _check_out_dir(
            out,
            option,
            [n for n in RUN_OUTPUTS if not (n == "run.mcap" and args.no_log or n == "video.mp4" and not video_options)],
        )
        ep = episode.Episode.build(sc, path, scenario_mod.data_dir_of(args.data_dir))
    except (scenario_mod.ScenarioError, scenario_mod.DataDirError, people.DatasetError, OutputPathError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except scenario_mod.FieldError as e:
        overridden = args.planner is not None and e.field[0] == "planner"
        where = "--planner" if overridden else scenario_mod.locate(path, e.field)
        print(f"error: {where}: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT

    from twin import interrupts, recording

    log = video = None
    try:  # the first writes: a folder the checks could not see is unwritable (e.g. /proc) fails here
        # a killed run's temporaries of every output go now, whichever outputs this run writes
        for name in RUN_OUTPUTS:
            outputs.clean_stale_temps(out / name)
        log = None if args.no_log else recording.Recorder(out / "run.mcap", ep)
        if video_options is not None:
            from twin import render

            video = render.LiveVideo(ep, out / "video.mp4", video_options)
    except OSError as e:
        if log is not None:
            log.abort(str(e))
        print(f"error: {_os_error(e, out)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    try:
        with video if video is not None else contextlib.nullcontext():
            result = _run_logged(ep, sc, not args.no_progress, log, () if video is None else (video,))
    except interrupts.Interrupted as e:
        kept = f"; {log.path} holds the episode so far" if log is not None and log.path.is_file() else ""
        print(f"error: {e}{kept}", file=sys.stderr)
        if video is not None and video.path.is_file():
            print(f"{video.path} holds the video so far", file=sys.stderr)
        return e.exit_status
    outputs.write_json(out / "metrics.json", result.metrics)
    # what ran: defaults filled in, and a scene's or map's obstacles among the file's own (as the log holds it)
    ran = ep.scenario
    outputs.write_yaml(
        out / "scenario.resolved.yaml", {"source": str(path), "sha256": ran.sha256(), **ran.model_dump(mode="json")}
    )
    _print_table(sc, result)
    print(
        f"wrote {out / 'metrics.json'} and {out / 'scenario.resolved.yaml'}"
        + (f" and {log.path}" if log is not None else "")
    )
    if video is not None:
        print(_video_summary(video.path, video.video.frames, video_options))
    if result.metrics["termination"] == "physics_error":
        print(f"error: {result.metrics['error']}", file=sys.stderr)
        return EXIT_SIM_FAILED
    return EXIT_OK


def _check_out_dir(folder: Path, option: str, files: list[str]) -> None:
    """Raise OutputPathError unless `folder` can be created or written, and `files` written into it."""
    atomic.check_writable(folder, option, folder=True)
    for name in files:
        if (folder / name).is_dir():
            raise OutputPathError(f"{option} {folder}: {folder / name} is a folder; remove it or give another folder")


def _run_logged(ep, sc: scenario_mod.Scenario, show: bool, log, observers: tuple = ()):
    """Run the episode into its log (None: no log). SIGINT/SIGTERM raise interrupts.Interrupted only
    between the log's writes; the log is then ended cleanly (footer, final name) before it propagates."""
    from twin import interrupts, metrics

    with interrupts.raised():
        try:
            result = _run_with_progress(ep, sc, show, ((log,) if log is not None else ()) + observers)
            result.metrics = metrics.reported(result.metrics, sc.physics.control_period_s)  # for the log and the file
        except BaseException as e:
            if log is not None:
                log.abort(str(e) or type(e).__name__)
            raise
        if log is not None:
            log.finish(result)
    return result


def _run_with_progress(ep, sc: scenario_mod.Scenario, show: bool, step_observers: tuple = ()):
    if not show:
        return ep.run(step_observers=step_observers)
    from tqdm import tqdm

    with tqdm(
        total=sc.timeout_s,
        unit="sim s",
        desc=sc.name,
        bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]",
        file=sys.stderr,
    ) as bar:

        def progress(t: float) -> None:
            bar.update(t - bar.n)

        return ep.run(progress, step_observers)


# twin.render.CAMERAS and DEFAULT_FPS, repeated: importing twin.render imports mujoco, which must
# wait until the GL backend is chosen (a test checks that they agree)
CAMERAS = ("overview", "topdown", "chase")
DEFAULT_FPS = 20.0
DEFAULT_SIZE = (640, 480)


def _add_video_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--camera",
        choices=CAMERAS,
        default=None,
        help="overview (whole scene, default), topdown (map view following the robot), chase (behind it)",
    )
    p.add_argument(
        "--fps", type=float, default=None, help=f"frames per second of simulated time (default {DEFAULT_FPS:g})"
    )
    p.add_argument("--width", type=int, default=None, help=f"pixels (default {DEFAULT_SIZE[0]}; odd sizes become even)")
    p.add_argument(
        "--height", type=int, default=None, help=f"pixels (default {DEFAULT_SIZE[1]}; odd sizes become even)"
    )
    p.add_argument(
        "--no-overlays", action="store_true", help="no goal, plan, samples, predictions, scan, trail or caption"
    )


def _video_options(args: argparse.Namespace, live: bool):
    """The video settings from the flags, after choosing the OpenGL backend (None: `twin run` without --video).

    Raises ValueError (with twin.gl.GLBackendError among them) for bad flags or no working backend.
    """
    from twin import gl

    flags = [f"--{name}" for name in ("camera", "fps", "width", "height") if getattr(args, name) is not None]
    flags += ["--no-overlays"] if args.no_overlays else []
    if live and not args.video:
        if flags:
            raise ValueError(f"{flags[0]} applies to videos only; add --video")
        gl.disable_for_physics()  # this run never renders: a broken MUJOCO_GL must not stop it
        return None
    width = args.width if args.width is not None else DEFAULT_SIZE[0]
    height = args.height if args.height is not None else DEFAULT_SIZE[1]
    even = (width - width % 2, height - height % 2)
    if even != (width, height):
        print(
            f"note: H.264 (yuv420p) needs even sizes; rendering {even[0]}x{even[1]} instead of {width}x{height}",
            file=sys.stderr,
        )
    try:
        gl.select_backend(note=lambda message: print(f"note: {message}", file=sys.stderr))
    except gl.GLBackendError as e:
        raise ValueError(str(e)) from None
    from twin import render

    return render.VideoOptions(
        camera=args.camera or "overview",
        fps=DEFAULT_FPS if args.fps is None else args.fps,
        width=even[0],
        height=even[1],
        overlays=not args.no_overlays,
    )


def _video_summary(path: Path, frames: int, options) -> str:
    return (
        f"wrote {path}: {frames} frames at {options.fps:g} fps, {options.width}x{options.height}, "
        f"{options.camera} camera, OpenGL {os.environ.get('MUJOCO_GL')}"
    )


def _render(args: argparse.Namespace) -> int:
    out = args.output if args.output is not None else args.log.with_suffix(".mp4")
    try:
        atomic.check_writable(out, "-o")
        options = _video_options(args, live=False)
    except ValueError as e:  # OutputPathError among them
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    from twin import interrupts, logread, render

    try:
        log = logread.read_log(args.log)
        log.scenario()
    except (ValueError, OSError) as e:  # LogError and pydantic's ValidationError are ValueErrors
        print(f"error: {args.log}: cannot be re-rendered: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not log.steps:
        print(f"error: {args.log}: holds no complete control step", file=sys.stderr)
        return EXIT_BAD_INPUT
    if not log.complete:
        print(
            f"note: {args.log} is incomplete (its run was killed); rendering its {len(log.steps)} complete steps",
            file=sys.stderr,
        )
    try:
        with interrupts.raised(), _progress(log.steps[-1].t_s, out.name, not args.no_progress) as progress:
            frames = render.render_log(
                log, out, options, progress, lambda line: print(f"note: {line}", file=sys.stderr)
            )
    except interrupts.Interrupted as e:
        kept = f"; {out} holds the video so far" if out.is_file() else ""
        print(f"error: {e}{kept}", file=sys.stderr)
        return e.exit_status
    except OSError as e:  # a place the checks could not see is unwritable (e.g. /proc); nothing is left
        print(f"error: {_os_error(e, out)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(_video_summary(out, frames, options))
    return EXIT_OK


def _dataset_split(arg: Path | None):
    """The univ leave-one-out split of the data directory, or a DataDirError saying how to fix it."""
    from planner.models import data

    d = scenario_mod.data_dir_of(arg)
    if d is None:
        raise scenario_mod.DataDirError(
            "no data directory: pass --data-dir DIR or set TWIN_DATA=DIR "
            "(the folder holding eth/ hotel/ univ/ zara1/ zara2/)"
        )
    scenario_mod.check_data_dir(d)
    try:
        return d, data.scene_split(d, "univ")
    except FileNotFoundError as e:
        raise scenario_mod.DataDirError(str(e)) from None


RL_MODELS = ("td3", "td3-bc", "cql")
NAR_ONLY = ("goal_noise", "ml_weight", "tracked_velocity", "max_windows", "resume")


def _train(args: argparse.Namespace) -> int:
    import shlex
    import time

    if args.model in RL_MODELS:
        return _train_rl(args)
    if args.init is not None:
        print("error: --init is for td3 (a td3-bc run to start from)", file=sys.stderr)
        return EXIT_BAD_INPUT
    args.batch = 256 if args.batch is None else args.batch
    args.eval_every = 250 if args.eval_every is None else args.eval_every

    import torch

    from planner.models import common, data, train

    # never planner/weights/ by default: a smoke run must not replace the shipped weights
    out = args.out or REPO / "renders" / "train" / f"{args.model}.pt"
    checkpoint = args.checkpoint or REPO / "renders" / "train" / f"{args.model}.ckpt"
    try:
        if args.ml_weight is not None and not args.ml_weight >= 0.0:
            raise ValueError(f"--ml-weight must be >= 0, got {args.ml_weight}")
        if args.goal_noise is not None and not args.goal_noise >= 0.0:
            raise ValueError(f"--goal-noise must be >= 0, got {args.goal_noise}")
        if (args.steps is not None and args.steps < 1) or args.batch < 1 or args.eval_every < 1:
            raise ValueError("--steps, --batch and --eval-every must be >= 1")
        if args.max_windows is not None and args.max_windows < 1:
            raise ValueError("--max-windows must be >= 1")
        # the outputs first: a bad path must not surface after the data is read and the run is done
        atomic.check_writable(out, "--out")
        atomic.check_writable(checkpoint, "--checkpoint")
        if common.same_file(out, checkpoint):
            raise ValueError(f"--out and --checkpoint are the same file ({out}): give them different paths")
        if args.resume and not checkpoint.is_file():
            raise ValueError(f"--resume: no checkpoint at {checkpoint} (pass --checkpoint PATH)")
        cfg = train.TrainConfig.for_model(
            args.model,
            steps=args.steps,
            batch=args.batch,
            seed=args.seed,
            eval_every=args.eval_every,
            goal_noise_m=args.goal_noise,
            ml_weight=args.ml_weight,
            tracked_velocity=args.tracked_velocity,
        )
        if args.resume:  # a weights file, a corrupt one or other settings: said before the data is read
            train.read_checkpoint(checkpoint, cfg)
        d, split = _dataset_split(args.data_dir)
        started = time.perf_counter()
        grid = cfg.windows_grid_s
        train_w, val_w = data.load_windows(split.train, grid_s=grid), data.load_windows(split.val, grid_s=grid)
    except (ValueError, scenario_mod.DataDirError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.max_windows is not None:
        g = torch.Generator().manual_seed(args.seed)
        train_w = train_w.subset(torch.randperm(len(train_w), generator=g)[: args.max_windows].numpy())
        val_w = val_w.subset(torch.randperm(len(val_w), generator=g)[: args.max_windows].numpy())
    print(
        f"{args.model}: {len(train_w)} training windows ({', '.join(p.name for p in split.train)}), "
        f"{len(val_w)} validation windows ({split.scene}/val), {cfg.steps} steps, seed {args.seed} "
        f"(windows read in {time.perf_counter() - started:.1f} s)",
        file=sys.stderr,
    )
    meta = {
        "data": {
            "split": "univ left out",
            "train_files": [p.name for p in split.train],
            "val_files": [p.name for p in split.val],
            "train_windows": len(train_w),
            "val_windows": len(val_w),
            "max_windows": args.max_windows,
            "grid_s": cfg.windows_grid_s,
        },
        "command": "twin " + " ".join(shlex.quote(a) for a in args.argv),
    }
    outputs.clean_stale_temps(out)
    outputs.clean_stale_temps(checkpoint)
    with _step_progress(cfg.steps, f"train {args.model}", not args.no_progress) as bar:
        try:
            result = train.train(
                cfg, train_w, val_w, out, checkpoint, checkpoint if args.resume else None, progress=bar, meta=meta
            )
        except ValueError as e:  # a checkpoint of other settings or other data
            print(f"error: {e}", file=sys.stderr)
            return EXIT_BAD_INPUT
        except OSError as e:  # writing the checkpoint or the weights failed (disk full, path gone)
            print(f"error: {_os_error(e, checkpoint, out)}", file=sys.stderr)
            return EXIT_BAD_INPUT
    print(
        f"wrote {out}: step {result.step}, train loss {result.train_loss:.4f}, best validation NLL "
        f"{result.best_val_nll:.4f} nats/step, {result.seconds:.0f} s of training (checkpoint {checkpoint})"
    )
    return EXIT_OK


def _train_rl(args: argparse.Namespace) -> int:
    """`twin train td3|td3-bc|cql` (twin.rl.train): the rl extra's libraries, the tune split's data."""
    import shlex

    given = [f"--{k.replace('_', '-')}" for k in NAR_ONLY if getattr(args, k) not in (None, False)]
    try:
        if given:
            raise ValueError(f"{', '.join(given)}: options of nar and niar, not of {args.model}")
        if args.init is not None and args.model != "td3":
            raise ValueError("--init is for td3 (a td3-bc run to start from)")
        import importlib.util

        missing = [m for m in ("stable_baselines3", "d3rlpy") if importlib.util.find_spec(m) is None]
        if missing:
            raise ValueError(f"{args.model} trains with the rl extra (no {', '.join(missing)}): pip install -e '.[rl]'")
        from twin.rl import train as rl_train

        cfg = rl_train.RLConfig.for_algorithm(
            args.model, steps=args.steps, seed=args.seed, eval_every=args.eval_every, batch=args.batch
        )
        out = args.out or REPO / "renders" / "train" / f"{args.model}.pt"
        folder = args.checkpoint or REPO / "renders" / "train" / args.model
        if args.init is not None:
            rl_train.check_init(args.init)
            if Path(args.init).resolve() == Path(folder).resolve():
                raise ValueError(f"--checkpoint {folder} is the --init run's folder: give the td3 run its own")
        if Path(out).resolve().parent == Path(folder).resolve() and Path(out).name in ("best.pt", "last.pt"):
            raise ValueError(f"--out {out}: the checkpoint folder's own {Path(out).name}; give another path")
        atomic.check_writable(out, "--out")
        atomic.check_writable(folder, "--checkpoint", folder=True)
        d = scenario_mod.data_dir_of(args.data_dir)
        if d is None:
            raise scenario_mod.DataDirError("no data directory: pass --data-dir DIR or set TWIN_DATA=DIR")
        scenario_mod.check_data_dir(d)
    except (ValueError, scenario_mod.DataDirError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    meta = {"command": "twin " + " ".join(shlex.quote(a) for a in args.argv), "init": str(args.init or "")}
    try:
        result = rl_train.run(cfg, d.resolve(), out, folder, not args.no_progress, meta, init=args.init)
    except OSError as e:
        print(f"error: {_os_error(e, folder, out)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except rl_train.ExportError as e:  # a bug, not the input: the checkpoints so far are kept
        print(f"error: {e} (the checkpoints so far are in {folder})", file=sys.stderr)
        return 1
    except ValueError as e:  # an --init run of other networks
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    print(
        f"wrote {out}: the policy of step {result['best_step']} (validation success {result['best_success']:.2f} "
        f"on {result['validation']['episodes']} tune picks); {result['run_seconds']:.0f} s of training and validation "
        f"(checkpoints in {folder})"
    )
    return EXIT_OK


def _os_error(e: OSError, *paths: Path) -> str:
    """An OSError as one line that names the file (the error's own, else the paths it may concern)."""
    name = e.filename if e.filename is not None else " or ".join(str(p) for p in paths)
    return f"cannot write {name}: {e.strerror or e}"


def _eval_predictor(args: argparse.Namespace) -> int:
    from planner.models import data, evaluate
    from planner.models.nar import NAR
    from planner.models.niar import NIAR

    try:
        if args.samples < 1 or args.goal_samples < 1:
            raise ValueError("--samples and --goal-samples must be >= 1")
        if args.max_windows is not None and args.max_windows < 1:
            raise ValueError("--max-windows must be >= 1")
        if args.out is not None:  # before the evaluation, not after it
            atomic.check_writable(args.out, "--out")
        nar, niar = NAR.load(args.nar), NIAR.load(args.niar)
        d, split = _dataset_split(args.data_dir)
        test_w = data.load_windows(split.test)
        train_w = data.load_windows(split.train)
    except (ValueError, FileNotFoundError, scenario_mod.DataDirError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    if args.max_windows is not None:
        test_w = evaluate.subset(test_w, args.max_windows, args.seed)
    with _step_progress(len(test_w), "eval", not args.no_progress) as bar:
        results = evaluate.evaluate(
            nar,
            niar,
            test_w,
            evaluate.fit_cv_noise(train_w),
            samples=args.samples,
            goal_samples=args.goal_samples,
            seed=args.seed,
            oracle=not args.no_oracle,
            progress=bar,
        )
    table = evaluate.markdown_table(
        results,
        len(test_w),
        args.samples,
        args.goal_samples,
        [p.name for p in split.test],
        short_history=evaluate.short_histories(test_w),
    )
    print(table, end="")
    if args.out is not None:
        try:
            outputs.write_bytes(args.out, table.encode())
        except OSError as e:
            print(f"error: {_os_error(e, args.out)} (the table is printed above)", file=sys.stderr)
            return EXIT_BAD_INPUT
        print(f"wrote {args.out}", file=sys.stderr)
    return EXIT_OK


@contextlib.contextmanager
def _step_progress(total: int, label: str, show: bool):
    """A progress callback `(n, terms)`: a tqdm bar over `total` with the latest terms as postfix."""
    if not show:
        yield lambda n, terms=None: None
        return
    from tqdm import tqdm

    with tqdm(total=total, desc=label, file=sys.stderr, dynamic_ncols=True) as bar:

        def update(n: int, terms: dict | None = None) -> None:
            bar.update(n - bar.n)
            if terms:
                bar.set_postfix({k: f"{v:.3f}" for k, v in terms.items()}, refresh=False)

        yield update


@contextlib.contextmanager
def _progress(total_s: float, label: str, show: bool):
    if not show:
        yield None
        return
    from tqdm import tqdm

    with tqdm(
        total=total_s,
        unit="sim s",
        desc=label,
        bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]",
        file=sys.stderr,
    ) as bar:
        yield lambda t: bar.update(t - bar.n)


def _print_table(sc: scenario_mod.Scenario, result) -> None:
    import statistics

    m = result.metrics
    rows = [
        (k, m[k])
        for k in (
            "termination",
            "success",
            "success_paper",
            "reached_goal",
            "collision_021",
            "collision_031",
            "person_contact",
            "obstacle_contact",
            "time_to_goal_s",
            "path_length_m",
            "min_person_distance_m",
            "final_goal_distance_m",
            "sim_time_s",
        )
    ]
    if result.plan_ms:
        rows.append(("plan_ms_median (wall clock)", statistics.median(result.plan_ms)))
    width = max(len(k) for k, _ in rows)
    print(f"\n{sc.name} (planner {sc.planner.name}, seed {sc.seed})")
    for key, value in rows:
        text = f"{value:.3f}" if isinstance(value, float) else str(value)
        print(f"  {key:<{width}}  {text}")


if __name__ == "__main__":
    sys.exit(main())
