"""MCAP recording cost: bytes per simulated second, and the episode loop's time with and without it.

Prints one JSON object. The workload is the CLI's: a UNIV window (`scenarios/univ_students003.yaml`,
students003 with about 50 people on stage, DWA; and `univ_students003_mppi.yaml`, MPPI, whose
plan, samples and predictions are logged too), the recorder's defaults, 10 Hz control, the 800-beam
lidar at 10 Hz, cut to SIM_S simulated seconds. Each repeat runs the same episode bare and recorded
(a fresh Episode each, interleaved so that drift hits all); the ratios are of the medians, measured
in the same run on the same machine. The recorded time includes opening, finishing and renaming
the file, with the default fsync per closed chunk. For the DWA scene also with max_samples 0 and 32
LINE_STRIPs on /plan/samples. Needs the ETH/UCY data (TWIN_DATA).
Run: `TWIN_DATA=... .venv/bin/python benchmarks/recording.py`.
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
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `twin run` has it (twin/cli.py), before numpy loads

from mcap.reader import make_reader  # noqa: E402

from twin import recording, regress, scenario  # noqa: E402
from twin.episode import Episode, EpisodeResult  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
REPEATS = 5
SIM_S = 10.0


def _episode(name: str) -> Episode:
    sc, path = scenario.load(REPO / "scenarios" / name)
    # a far goal keeps every repeat running the full SIM_S whatever the planner does
    sc = sc.model_copy(update={"timeout_s": SIM_S, "goal": sc.goal.model_copy(update={"x": 1000.0})})
    return Episode.build(sc, path, scenario.data_dir_of(None))


def _timed(name: str, max_samples: int | None, log: Path) -> tuple[dict[str, float], EpisodeResult]:
    """Times (s) of one fresh episode recorded with `max_samples` (None: no recorder), and its result.

    wall: perf_counter; cpu: this process's CPU time, all threads (less disturbed by other load
    on the machine than wall time); inside: the main thread's CPU time spent in the recorder
    itself (open, every step, finish), which is single-threaded.
    """
    ep = _episode(name)
    inside = 0.0
    t0, c0 = time.perf_counter(), time.process_time()
    if max_samples is None:
        result = ep.run()
    else:
        a = time.thread_time()
        rec = recording.Recorder(log, ep, max_samples=max_samples)
        inside += time.thread_time() - a

        def observer(view) -> None:
            nonlocal inside
            a = time.thread_time()
            rec(view)
            inside += time.thread_time() - a

        result = ep.run(step_observers=(observer,))
        a = time.thread_time()
        rec.finish(result)
        inside += time.thread_time() - a
    return {"wall": time.perf_counter() - t0, "cpu": time.process_time() - c0, "inside": inside}, result


SCENES = {  # scene -> the recorder's max_samples to compare (None: no recorder)
    "univ_students003.yaml": {"bare": None, "samples_0": 0, "samples_16": 16, "samples_32": 32},
    "univ_students003_mppi.yaml": {"bare": None, "samples_16": 16},
}


def _scene(name: str, configs: dict[str, int | None], tmp: Path) -> dict[str, object]:
    times: dict[str, list[dict[str, float]]] = {k: [] for k in configs}
    sizes: dict[str, int] = {}
    for _ in range(REPEATS):
        for config, max_samples in configs.items():  # interleaved: drift and load hit every config
            log = tmp / f"{config}.mcap"
            dt, result = _timed(name, max_samples, log)
            times[config].append(dt)
            if max_samples is None:
                bare_state = result.final_state
            else:
                assert (result.final_state == bare_state).all(), "recording changed the simulation"
                sizes[config] = log.stat().st_size
            steps, sim_s = result.metrics["steps"], result.metrics["sim_time_s"]
    with open(tmp / "samples_16.mcap", "rb") as f:
        summary = make_reader(f).get_summary()

    def median(config: str, kind: str) -> float:
        return statistics.median(t[kind] for t in times[config])

    out: dict[str, object] = {
        "scenario": f"scenarios/{name} (goal moved out of reach)",
        "sim_s": sim_s,
        "control_steps": steps,
        "mcap_bytes_per_sim_s": sizes["samples_16"] / sim_s,
        "uncompressed_bytes_per_sim_s": sum(c.uncompressed_size for c in summary.chunk_indexes) / sim_s,
        "chunks": len(summary.chunk_indexes),
        "messages": summary.statistics.message_count,
        "loop_wall_s_median_bare": median("bare", "wall"),
        "loop_cpu_s_median_bare": median("bare", "cpu"),
        "recording_overhead_ratio_cpu": median("samples_16", "cpu") / median("bare", "cpu"),
        "recording_overhead_ratio_wall": median("samples_16", "wall") / median("bare", "wall"),
    }
    for config in configs:
        if config != "bare":
            out[f"{config}_overhead_ratio_cpu"] = median(config, "cpu") / median("bare", "cpu")
            out[f"{config}_recorder_ms_per_step"] = median(config, "inside") / steps * 1e3
            out[f"{config}_mcap_bytes_per_sim_s"] = sizes[config] / sim_s
    return out


def main() -> None:
    out: dict[str, object] = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpu_fp_flags": regress.fingerprint()["cpu_fp_flags"],
        "repeats": REPEATS,
        "default_max_samples": 16,
    }
    with tempfile.TemporaryDirectory() as tmp:
        for name, configs in SCENES.items():
            out[name] = _scene(name, configs, Path(tmp))
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
