"""The Gymnasium environment's overhead: environment steps against the bare episode loop.

Prints one JSON object. The workload is a bench takeover on the UNIV test windows (`LoCoBotTwin/UnivBench-v0`,
window 0, rep 0: about 50 people on stage, capsules, intangible; needs TWIN_DATA) and the shipped
default scenario (`scenarios/default.yaml`: legged, tangible people), each driven 10 s with one
constant command. The bare loop is the same episode's `Run` stepped with that command, no environment
around it (what `twin run` does, less its planner); the environment adds the observation dictionary
(the five nearest people's histories in the robot frame) and the reward, at one control step an
environment step (`steps_per_action=1`, the worst case) and at the default four. Medians over repeats,
the loops alternating in one process; the ratio is the issue's measure (goal: at most 1.1). Run:
`.venv/bin/python benchmarks/gym_env.py`.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as `twin run` has it (twin/cli.py), before numpy loads

import gymnasium  # noqa: E402
import mujoco  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import planner.api as papi  # noqa: E402
import twin.gym  # noqa: E402, F401  (registers the ids)
from twin import scenario  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
REPEATS = 15
SIM_S = 10.0
ACTION = np.array([0.5, 0.2], np.float32)  # 0.35 m/s, 0.2 rad/s


def _env(kind: str, steps_per_action: int) -> gymnasium.Env:
    if kind == "univ":
        return gymnasium.make(
            "LoCoBotTwin/UnivBench-v0", split="test", steps_per_action=steps_per_action, end_on_collision=False
        )
    path = REPO / "scenarios/default.yaml"
    return gymnasium.make(
        "LoCoBotTwin/Scenario-v0", scenario=path, steps_per_action=steps_per_action, end_on_collision=False
    )


def _reset(env: gymnasium.Env, kind: str) -> None:
    env.reset(seed=0, options={"window": 0, "rep": 0} if kind == "univ" else None)


def _bare(env: gymnasium.Env, kind: str) -> float:
    """The episode's own Run, stepped with the action's command for SIM_S (the environment only built it)."""
    _reset(env, kind)
    run = env.unwrapped._run
    limits = env.unwrapped._limits
    cmd = papi.Command(float(ACTION[0]) * limits.v_max_mps, float(ACTION[1]) * limits.w_max_radps)
    steps = int(round(SIM_S / 0.1))
    t0 = time.perf_counter()
    for _ in range(steps):
        run.act(cmd)
    return time.perf_counter() - t0


def _stepped(env: gymnasium.Env, kind: str, steps_per_action: int) -> float:
    _reset(env, kind)
    steps = int(round(SIM_S / 0.1)) // steps_per_action
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(ACTION)
    return time.perf_counter() - t0


def main() -> None:
    kinds = ["default"] + (["univ"] if scenario.data_dir_of(None) is not None else [])
    out: dict = {
        "python": platform.python_version(),
        "mujoco": mujoco.__version__,
        "gymnasium": gymnasium.__version__,
        "machine": platform.machine(),
        "repeats": REPEATS,
        "sim_s": SIM_S,
    }
    for kind in kinds:
        envs = {k: _env(kind, k) for k in (1, 4)}
        times: dict[str, list[float]] = {"bare": [], "env_1": [], "env_4": []}
        for _ in range(REPEATS):
            times["bare"].append(_bare(envs[1], kind))
            times["env_1"].append(_stepped(envs[1], kind, 1))
            times["env_4"].append(_stepped(envs[4], kind, 4))
        med = {k: statistics.median(v) for k, v in times.items()}
        out[kind] = {
            "bare_loop_s": med["bare"],
            "env_1_step_s": med["env_1"],
            "env_4_steps_s": med["env_4"],
            "env_1_over_bare": med["env_1"] / med["bare"],
            "env_4_over_bare": med["env_4"] / med["bare"],
            "env_steps_per_s_1": int(round(SIM_S / 0.1)) / med["env_1"],
            "env_steps_per_s_4": int(round(SIM_S / 0.1)) // 4 / med["env_4"],
        }
        for env in envs.values():
            env.close()
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
