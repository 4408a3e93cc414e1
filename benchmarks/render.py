"""Video rendering speed: the pipeline (overlays, caption, H.264 encoding) against a bare `mujoco.Renderer`
loop on the same frames, at the CLI's defaults (`twin run --video` and `twin render`: 20 fps, 640x480)
and at 1280x720; in this process, and through `twin render LOG` end to end.

The default scenario is simulated once for --sim-s seconds with the recorder on (planner included, not
timed); everything then works from that log, so every mode draws the same frames: the log's control
steps at the video rate, poses interpolated between them (twin.render.Video's frames).

- bare: pose the scene, `Renderer.update_scene` with the same camera, `Renderer.render()` for each frame
- overlays: twin.render.SceneRenderer.render of the same frames (overlay geometry, caption), discarded
- full: twin.render.Video + VideoWriter to an MP4 (what `twin run --video` adds to a run), ffmpeg's finish
  included
- cli (640x480): `twin render LOG -o X.mp4 --no-progress` in a child process, exec to exit: start-up,
  the GL probe, log decoding, world build, render and encode, against bare on the same frames

Modes alternate within each repeat (drift and load hit all of them); medians over repeats; ratios of
medians from the same run. Prints one JSON object (kept as benchmarks/render.json). Run:
`.venv/bin/python benchmarks/render.py [--sim-s S] [--repeats N] [--sizes 640x480,1280x720]`
(MUJOCO_GL honoured, else EGL then OSMesa are probed).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from twin import gl  # noqa: E402

PROBE = gl.select_backend()  # before mujoco is imported

import mujoco  # noqa: E402

from twin import logread, recording, render, scenario  # noqa: E402
from twin import world as world_mod  # noqa: E402
from twin.episode import Episode  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
SCENARIO = REPO / "scenarios" / "default.yaml"
CLI_SIZE = (640, 480)  # twin.cli.DEFAULT_SIZE


def record(sim_s: float, path: Path) -> None:
    """The default scenario for sim_s seconds, logged to `path` as `twin run` logs it."""
    sc, scenario_path = scenario.load(SCENARIO)
    ep = Episode.build(sc.model_copy(update={"timeout_s": sim_s}), scenario_path, None)
    log = recording.Recorder(path, ep)
    log.finish(ep.run(step_observers=(log,)))


class _Frames:
    """Stands in for a SceneRenderer in a Video: keeps each frame's arguments, renders nothing."""

    def __init__(self, options: render.VideoOptions, sc: scenario.Scenario) -> None:
        self.options, self.scenario, self.calls = options, sc, []

    def render(self, *args):
        self.calls.append(args)


class _Discard:
    def write(self, frame) -> None:
        pass


def frames_of(snaps: list[render.Snapshot], options: render.VideoOptions, sc: scenario.Scenario) -> list[tuple]:
    """(snapshot, first, trail, caption) of every frame a video of `snaps` has."""
    stub = _Frames(options, sc)
    video = render.Video(stub, _Discard(), "bench")
    for s in snaps:
        video.push(s)
    video.finish()
    return stub.calls


def bare(scene: render.SceneRenderer, frames: list[tuple]) -> float:
    """Seconds for a plain Renderer loop over the frames (posing, update_scene, render)."""
    r = scene.renderer
    t0 = time.perf_counter()
    for snap, first, _, _ in frames:
        scene.pose(snap)
        r.update_scene(scene.data, scene.rig.place(snap, first), scene.option)
        r.render()
    return time.perf_counter() - t0


def overlays(scene: render.SceneRenderer, frames: list[tuple]) -> float:
    t0 = time.perf_counter()
    for args in frames:
        scene.render(*args)
    return time.perf_counter() - t0


def full(scene: render.SceneRenderer, snaps: list[render.Snapshot], out: Path) -> float:
    opts = scene.options
    t0 = time.perf_counter()
    with render.VideoWriter(out, opts.width, opts.height, opts.fps, opts.crf, opts.preset) as writer:
        video = render.Video(scene, writer, "bench")
        for s in snaps:
            video.push(s)
        video.finish()
    return time.perf_counter() - t0


def cli(log: Path, out: Path) -> float:
    """Seconds from exec to exit of `twin render LOG` with the CLI's defaults."""
    argv = [sys.executable, "-m", "twin.cli", "render", str(log), "-o", str(out), "--no-progress"]
    t0 = time.perf_counter()
    subprocess.run(argv, check=True, capture_output=True, cwd=REPO)
    return time.perf_counter() - t0


def measure(log: logread.LogContents, log_path: Path, size: tuple[int, int], repeats: int, tmp: Path) -> dict:
    width, height = size
    sc, _ = render.drawable(log.scenario())
    world = world_mod.build(sc, len(log.people_ids))
    snaps = list(render.log_snapshots(log))
    opts = render.VideoOptions(camera="overview", fps=render.DEFAULT_FPS, width=width, height=height)
    frames = frames_of(snaps, opts, sc)
    scene = render.SceneRenderer(world, sc, opts, log.people_ids)
    with_cli = size == CLI_SIZE
    try:
        overlays(scene, frames[:3])  # warm up: GL buffers, font
        times: dict[str, list[float]] = {k: [] for k in ("bare", "overlays", "full", "cli")}
        for _ in range(repeats):
            times["bare"].append(bare(scene, frames))
            times["overlays"].append(overlays(scene, frames))
            times["full"].append(full(scene, snaps, tmp / "bench.mp4"))
            if with_cli:
                times["cli"].append(cli(log_path, tmp / "cli.mp4"))
    finally:
        scene.close()
    med = {k: statistics.median(v) for k, v in times.items() if v}
    out = {
        "frames": len(frames),
        "bare_s_median": med["bare"],
        "bare_renderer_fps": len(frames) / med["bare"],
        "overlays_fps": len(frames) / med["overlays"],
        "full_pipeline_fps": len(frames) / med["full"],
        "overlays_over_bare_time_ratio": med["overlays"] / med["bare"],
        "full_over_bare_time_ratio": med["full"] / med["bare"],
        "times_s": {k: v for k, v in times.items() if v},
    }
    if with_cli:
        out["cli_render_s_median"] = med["cli"]
        out["cli_over_bare_time_ratio"] = med["cli"] / med["bare"]
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--sim-s", type=float, default=10.0, help="simulated seconds of the clip (default 10)")
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--sizes", default="640x480,1280x720", help="comma-separated WxH (the CLI's only at 640x480)")
    args = p.parse_args()
    sizes = [tuple(int(v) for v in s.split("x")) for s in args.sizes.split(",")]
    results = {}
    with tempfile.TemporaryDirectory() as folder:
        tmp = Path(folder)
        record(args.sim_s, tmp / "run.mcap")
        log = logread.read_log(tmp / "run.mcap")
        for size in sizes:
            results[f"{size[0]}x{size[1]}"] = measure(log, tmp / "run.mcap", size, args.repeats, tmp)
    print(
        json.dumps(
            {
                "benchmark": "render",
                "gl_backend": os.environ.get("MUJOCO_GL"),
                "gl_renderer": PROBE.detail,
                "camera": "overview",
                "fps": render.DEFAULT_FPS,
                "sim_s": args.sim_s,
                "repeats": args.repeats,
                "load_average_at_end": os.getloadavg(),
                "mujoco": mujoco.__version__,
                "python": platform.python_version(),
                "cpus": os.cpu_count(),
                "results": results,
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
