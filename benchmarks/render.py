"""Video rendering speed: the full pipeline (overview camera, overlays, caption, H.264 encoding) vs a bare
`mujoco.Renderer` loop on the same scene, at 640x480 and 1280x720.

The default scenario is simulated once (planner included, not timed) and its control-step snapshots
kept; every mode then renders the same frames (fps = the control rate, so one frame per step):

- bare: pose the scene, `Renderer.update_scene` with the same camera, `Renderer.render()`; nothing else
- overlays: twin.render.SceneRenderer (overlay geometry and caption), frames discarded
- full: twin.render.Video + VideoWriter to an MP4 (what `twin run --video` does), including ffmpeg's finish

Prints one JSON object; medians over repeats, ratios from the same run on the same scene, so they
compare across machines. Run: `.venv/bin/python benchmarks/render.py` (MUJOCO_GL honoured, else EGL
then OSMesa are probed).
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from twin import gl  # noqa: E402

PROBE = gl.select_backend()  # before mujoco is imported

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from twin import render, scenario  # noqa: E402
from twin.episode import Episode  # noqa: E402

REPEATS = 5
SIM_S = 4.0
SIZES = ((640, 480), (1280, 720))
SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "default.yaml"


def snapshots() -> tuple[Episode, list[render.Snapshot]]:
    sc, path = scenario.load(SCENARIO)
    ep = Episode.build(sc.model_copy(update={"timeout_s": SIM_S}), path, None)
    live = render.LiveVideo.__new__(render.LiveVideo)  # its snapshot() only; no renderer, no file
    live._lidar_every, live._hits = ep.scenario.lidar_every, None
    snaps: list[render.Snapshot] = []
    ep.run(step_observers=(lambda view: snaps.append(live.snapshot(view)),))
    return ep, snaps


def bare(scene: render.SceneRenderer, snaps: list[render.Snapshot]) -> float:
    """Seconds for a plain Renderer loop over the snapshots (posing, update_scene, render)."""
    r = scene.renderer
    t0 = time.perf_counter()
    for s in snaps:
        scene.pose(s)
        r.update_scene(scene.data, scene.rig.place(s, snaps[0]))
        r.render()
    return time.perf_counter() - t0


def overlays(scene: render.SceneRenderer, snaps: list[render.Snapshot]) -> float:
    trail = np.array([s.base_pos[:2] for s in snaps])
    t0 = time.perf_counter()
    for i, s in enumerate(snaps):
        scene.render(s, snaps[0], trail[: i + 1], ["default (dwa)   t 0.00 s", "goal 10.00 m"])
    return time.perf_counter() - t0


def full(scene: render.SceneRenderer, snaps: list[render.Snapshot], tmp: Path) -> float:
    opts = scene.options
    t0 = time.perf_counter()
    with render.VideoWriter(tmp / "bench.mp4", opts.width, opts.height, opts.fps, opts.crf, opts.preset) as writer:
        video = render.Video(scene, writer, "bench")
        for s in snaps:
            video.push(s)
        video.finish()
    return time.perf_counter() - t0


def main() -> None:
    ep, snaps = snapshots()
    fps = 1.0 / ep.scenario.physics.control_period_s
    frames = int(SIM_S * fps + 1e-9) + 1
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for width, height in SIZES:
            opts = render.VideoOptions(camera="overview", fps=fps, width=width, height=height)
            scene = render.SceneRenderer(ep.world, ep.scenario, opts, ep.people_ids)
            overlays(scene, snaps[:3])  # warm up: GL buffers, font
            times = {"bare": [], "overlays": [], "full": []}
            for _ in range(REPEATS):
                times["bare"].append(bare(scene, snaps))
                times["overlays"].append(overlays(scene, snaps))
                times["full"].append(full(scene, snaps, Path(tmp)))
            scene.close()
            med = {k: statistics.median(v) for k, v in times.items()}
            results[f"{width}x{height}"] = {
                "bare_renderer_fps": len(snaps) / med["bare"],
                "overlays_fps": len(snaps) / med["overlays"],
                "full_pipeline_fps": frames / med["full"],
                "full_over_bare_time_ratio": (med["full"] / frames) / (med["bare"] / len(snaps)),
            }
    print(
        json.dumps(
            {
                "benchmark": "render",
                "gl_backend": os.environ.get("MUJOCO_GL"),
                "gl_renderer": PROBE.detail,
                "camera": "overview",
                "frames_per_repeat": frames,
                "repeats": REPEATS,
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
