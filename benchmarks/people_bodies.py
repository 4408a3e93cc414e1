"""People's bodies: the episode loop with legged people against capsules, for 10, 40 and 100 people.

Prints one JSON object. Each crowd walks circles around the robot (radii 2-9 m, 1.0-1.5 m/s, so every
person is on stage, inside the lidar's range and moving: the gait runs for all of them, and nobody
comes within reach of the robot, so no one's legs swing between control steps: `PeopleBodies.near`),
with a robot that stands at the centre (the `constant` planner's default command, zero; nobody touches it): the
twin's own loop cost, physics, people, lidar, observation, metrics, without contacts. For each count
and each of `tangible: true` (the default: people are placed at every physics substep and collide)
and `false` (placed at control steps), the loop's median wall time over repeats with `people.body:
capsule` and with `legged`, run alternately in one process, and their ratio (the issue's goal: at
most 1.5x); also the lidar scan's median time for each. Run: `.venv/bin/python benchmarks/people_bodies.py`.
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

from twin import scenario  # noqa: E402
from twin.episode import Episode  # noqa: E402

REPEATS = 5
SIM_S = 10.0
COUNTS = (10, 40, 100)


def _crowd(tmp: Path, n_people: int, body: str, tangible: bool) -> Path:
    rng = np.random.default_rng(n_people)
    radius = rng.uniform(2.0, 9.0, n_people)
    omega = rng.uniform(1.0, 1.5, n_people) / radius * rng.choice([-1.0, 1.0], n_people)
    phase = rng.uniform(0, 2 * np.pi, n_people)
    rows = []
    for k in range(int(SIM_S / 0.4) + 2):
        a = phase + omega * 0.4 * k
        for i in range(n_people):
            rows.append(f"{10 * k:.1f}\t{i + 1:.1f}\t{radius[i] * np.cos(a[i]):.3f}\t{radius[i] * np.sin(a[i]):.3f}\n")
    (tmp / f"walk{n_people}.txt").write_text("".join(rows))
    path = tmp / f"walk{n_people}_{body}_{tangible}.yaml"
    path.write_text(f"""
version: 1
name: bench
timeout_s: {SIM_S}
goal: {{x: 100.0, y: 0.0}}
people: {{file: walk{n_people}.txt, tangible: {str(tangible).lower()}, body: {body}}}
planner: {{name: constant}}
""")
    return path


def _episode(path: Path) -> Episode:
    sc, p = scenario.load(path)
    return Episode.build(sc, p, None)


def _scan_ms(path: Path) -> float:
    ep = _episode(path)
    ep.bodies.apply(ep.replay.state(1.0))
    mujoco.mj_forward(ep.world.model, ep.world.data)
    times = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        for _ in range(100):
            ep.lidar.scan()
        times.append((time.perf_counter() - t0) / 100 * 1e3)
    return statistics.median(times)


def main() -> None:
    out: dict[str, object] = {
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "machine": platform.machine(),
        "repeats": REPEATS,
        "sim_s": SIM_S,
    }
    with tempfile.TemporaryDirectory() as tmp:
        for tangible in (True, False):
            for n in COUNTS:
                paths = {body: _crowd(Path(tmp), n, body, tangible) for body in ("capsule", "legged")}
                loop: dict[str, list[float]] = {"capsule": [], "legged": []}
                for _ in range(REPEATS):
                    for body, path in paths.items():  # alternately, so drift in the machine hits both
                        ep = _episode(path)
                        t0 = time.perf_counter()
                        metrics = ep.run().metrics
                        loop[body].append(time.perf_counter() - t0)
                        assert metrics["termination"] == "timeout" and not metrics["person_contact"], metrics
                capsule, legged = statistics.median(loop["capsule"]), statistics.median(loop["legged"])
                out[f"{n}_people{'' if tangible else '_intangible'}"] = {
                    "capsule_loop_s": capsule,
                    "legged_loop_s": legged,
                    "legged_over_capsule": legged / capsule,
                    "capsule_realtime_factor": SIM_S / capsule,
                    "legged_realtime_factor": SIM_S / legged,
                    "capsule_scan_ms": _scan_ms(paths["capsule"]),
                    "legged_scan_ms": _scan_ms(paths["legged"]),
                }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
