"""Simulation speed: the full control loop without a planner vs a bare mj_step loop; lidar scan cost.

Prints one JSON object. Medians over repeats; the ratio is measured in the same run on the same
model, so it is comparable across machines. Two scenes: 10 people standing on a ring (synthetic), and
the real workload, a UNIV window (`scenarios/univ_students003.yaml`, about 50 people on stage of 110
replayed; needs TWIN_DATA, else left out), each with a planner that always commands the same (the
twin's own loop cost: physics, people, lidar, observation, metrics), people as capsules. Run:
`.venv/bin/python benchmarks/loop.py`.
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

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `twin run` has it (twin/cli.py), before numpy loads

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import planner.api as papi  # noqa: E402
from twin import scenario  # noqa: E402
from twin.episode import Episode  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
REPEATS = 5
SIM_S = 10.0


class Idle:
    """A planner that always stops: isolates the twin's own loop cost."""

    name = "idle"

    def reset(self, seed: int) -> None:
        pass

    def plan(self, obs: papi.Observation) -> tuple[papi.Command, papi.PlanInfo]:
        return papi.Command(0.2, 0.1), papi.PlanInfo()


def _crowd(tmp: Path, n_people: int, seconds: float) -> Path:
    # n people standing on a ring of radius 3 m around the robot, recorded for the whole run
    rows = []
    angles = np.linspace(0, 2 * np.pi, n_people, endpoint=False)
    for k in range(int(seconds / 0.4) + 2):
        for i, a in enumerate(angles):
            rows.append(f"{10 * k:.1f}\t{i + 1:.1f}\t{3 * np.cos(a):.2f}\t{3 * np.sin(a):.2f}\n")
    (tmp / "ring.txt").write_text("".join(rows))
    path = tmp / "bench.yaml"
    path.write_text(f"""
version: 1
name: bench
timeout_s: {seconds}
goal: {{x: 100.0, y: 0.0}}
people: {{file: ring.txt, tangible: false}}
""")
    return path


def _episode(path: Path, seconds: float | None = None) -> Episode:
    sc, p = scenario.load(path)
    if seconds is not None:
        sc = sc.model_copy(update={"timeout_s": seconds})
    # capsule people, as this benchmark measured before legged bodies became the default
    # (benchmarks/people_bodies.py measures legged people against capsules)
    sc = sc.model_copy(update={"people": sc.people.model_copy(update={"body": "capsule"})})
    ep = Episode.build(sc, p, scenario.data_dir_of(None))
    ep.planner = Idle()
    return ep


def _loop_over_bare(path: Path, seconds: float | None = None) -> dict[str, float]:
    """The episode loop's time against bare mj_step on the same model and the same number of steps."""
    loop_s, bare_s = [], []
    for _ in range(REPEATS):
        ep = _episode(path, seconds)
        t0 = time.perf_counter()
        ep.run()
        loop_s.append(time.perf_counter() - t0)
        ep = _episode(path, seconds)
        m, d = ep.world.model, ep.world.data
        n = int(round(ep.scenario.timeout_s / m.opt.timestep)) + ep.scenario.physics.substeps
        d.ctrl[:] = 5.0
        t0 = time.perf_counter()
        for _ in range(n):
            mujoco.mj_step(m, d)
        bare_s.append(time.perf_counter() - t0)
    steps = int(round(ep.scenario.timeout_s / m.opt.timestep))
    return {
        "loop_physics_steps_per_s": steps / statistics.median(loop_s),
        "bare_mj_step_per_s": n / statistics.median(bare_s),
        "loop_over_bare_time_ratio": statistics.median(loop_s) / statistics.median(bare_s) * n / steps,
        "loop_realtime_factor": ep.scenario.timeout_s / statistics.median(loop_s),
    }


def main() -> None:
    out: dict[str, object] = {
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "machine": platform.machine(),
        "repeats": REPEATS,
        "sim_s": SIM_S,
    }
    with tempfile.TemporaryDirectory() as tmp:
        out.update(_loop_over_bare(_crowd(Path(tmp), 10, SIM_S)))
        if scenario.data_dir_of(None) is not None:
            univ = _loop_over_bare(REPO / "scenarios" / "univ_students003.yaml", SIM_S)
            out.update({f"univ_{k}": v for k, v in univ.items()})

        for n_people in (10, 30):
            ep = _episode(_crowd(Path(tmp), n_people, 2.0))
            ep.bodies.apply(ep.replay.state(0.0))
            mujoco.mj_forward(ep.world.model, ep.world.data)
            times = []
            for _ in range(REPEATS):
                t0 = time.perf_counter()
                for _ in range(100):
                    ep.lidar.scan()
                times.append((time.perf_counter() - t0) / 100)
            out[f"lidar_scan_ms_800_beams_{n_people}_people"] = statistics.median(times) * 1e3
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
