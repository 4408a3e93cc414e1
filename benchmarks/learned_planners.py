"""Plan time per step of the learned planners against plain `mppi` (constant velocity), one run.

Prints one JSON object. The problem is benchmarks/planners.py's: N_s = 800 samples, T = 12 steps
of 0.4 s, 5 people within 5 m, the LoCoBot limits, an 800-beam scan of a room with a wall.

- `plan_ms`: one full `plan(obs)` call of each planner, with its defaults (everything included:
  people, sub-goal, costmap, the predictor's `begin` (encoders, ComputeHumanGoals), sampling,
  window clipping, prediction given every plan, critics, update, PlanInfo). The planners are called
  in turn, call by call, so that a load change on the machine hits them alike; medians over
  `--repeats` calls after a warm-up.
- `ratio_over_mppi`: each median over plain mppi's median from the same run.
- `<name> threads=2`: mppi-nar and mppi-niar with `threads: 2` (torch on both cores while planning).
- `predictor_ms`: the learned predictors alone on the prepared problem: `begin` (once per
  planning step) and `predict` for K = 800 plans (once per MPPI iteration; CEM does it 3 times).
- `nar_rollout_ms_by_size`: the NAR rollout of `predict` alone for fresh models of other widths.
- `in_episode` (with `--episodes N` and the data, `TWIN_DATA`): the same planners' plan steps inside
  real bench episodes (N test windows spread over the 412, each planner on the same window and
  replaced person in turn, people intangible): the median over every plan call, and its ratio over
  mppi's. The synthetic problem above has 5 people in a room; a UNIV window's crowd, costmap and
  goals are the workload the bench pays.

Weights: planner/weights/<model>.pt; while they are absent, freshly initialised models of the
default size are used (speed does not depend on the weights' values) and `weights` says so.
Threads: the planners' default (1 intra-op thread while planning; see SamplingParams.threads).

Run: `.venv/bin/python benchmarks/learned_planners.py [--repeats 50] [--all] [--episodes 6]`
(`--all` adds cem-nar, cem-niar, cem-hybrid, cem-hybrid-l, dwa-nar, gcbc-nar and gcbc-niar).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.planners import observation  # noqa: E402
from planner import learned  # noqa: E402
from planner.models.nar import NAR, NARConfig  # noqa: E402
from planner.models.niar import NIAR  # noqa: E402
from planner.registry import make  # noqa: E402
from planner.sampling import torch_threads  # noqa: E402
from tests.planner.toyworld import CONTEXT  # noqa: E402

WARMUP = 5
MAIN = ("mppi", "mppi-nar", "mppi-niar")
TWO_THREADS = ("mppi-nar", "mppi-niar")
OTHERS = ("cem-nar", "cem-niar", "cem-hybrid", "cem-hybrid-l", "dwa-nar", "gcbc-nar", "gcbc-niar")


def weights(folder: Path) -> tuple[dict[str, str], str]:
    """Paths of the NAR and NIAR weights: the shipped ones, or fresh models written to `folder`."""
    shipped = {m: learned.default_weights(m) for m in ("nar", "niar")}
    if all(p.is_file() for p in shipped.values()):
        return {m: str(p) for m, p in shipped.items()}, "shipped (planner/weights)"
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        NAR().save(folder / "nar.pt")
        NIAR().save(folder / "niar.pt")
    return {m: str(folder / f"{m}.pt") for m in ("nar", "niar")}, "fresh default-size models (no shipped weights yet)"


def predictor_params(planner: str, paths: dict[str, str]) -> dict[str, object]:
    if planner == "mppi":
        return {}
    if planner.endswith("-niar"):
        return {"predictor_params": {"weights": paths["niar"]}}
    return {"predictor_params": {"weights": paths["nar"], "goal_weights": paths["niar"]}}


def median_ms(times: list[float]) -> float:
    return statistics.median(times) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50)
    parser.add_argument("--all", action="store_true", help="also time the CEM, DWA and GCBC presets")
    parser.add_argument("--episodes", type=int, default=0, help="also time N bench episodes (needs TWIN_DATA)")
    args = parser.parse_args()
    obs = observation()
    with tempfile.TemporaryDirectory() as tmp:
        paths, source = weights(Path(tmp))
        names = MAIN + (OTHERS if args.all else ())
        planners = {}
        for name in names:
            planner = make(name, CONTEXT, **predictor_params(name, paths))
            planner.reset(0)
            planners[name] = planner
        # the same planners on both cores (`threads: 2`); the default is one thread
        # (SamplingParams.threads), which the rest of this file measures
        for name in TWO_THREADS:
            planner = make(name, CONTEXT, threads=2, **predictor_params(name, paths))
            planner.reset(0)
            planners[f"{name} threads=2"] = planner
        out: dict[str, object] = {
            "python": platform.python_version(),
            "torch": torch.__version__,
            "machine": platform.machine(),
            "cpu_count": os.cpu_count(),
            "load_average_1min": os.getloadavg()[0],
            "repeats": args.repeats,
            "samples": 800,
            "horizon_steps": 12,
            "step_s": 0.4,
            "weights": source,
            "people": planners["mppi"].core.prepare(obs).scene.count,
        }
        for planner in planners.values():
            for _ in range(WARMUP):
                planner.plan(obs)
        sinks: dict[str, list[float]] = {name: [] for name in planners}
        for _ in range(args.repeats):  # interleaved
            for name, planner in planners.items():
                t0 = time.perf_counter()
                planner.plan(obs)
                sinks[name].append(time.perf_counter() - t0)
        plan = {name: median_ms(times) for name, times in sinks.items()}
        out["plan_ms"] = plan
        out["ratio_over_mppi"] = {name: plan[name] / plan["mppi"] for name in plan if name != "mppi"}

        # the predictors alone, on the problem as mppi-nar / mppi-niar prepare it
        breakdown: dict[str, dict[str, float]] = {}
        for name in ("mppi-nar", "mppi-niar"):
            core = planners[name].core
            problem = core.prepare(obs)
            plans = core.dynamics.rollout(problem.start, torch.zeros(800, 12, 2))
            predictor = core.predictor
            begin, predict = [], []
            with torch_threads(1):
                for i in range(WARMUP + args.repeats):
                    t0 = time.perf_counter()
                    predictor.begin(problem.scene)
                    t1 = time.perf_counter()
                    predictor.predict(problem.scene, plans)
                    t2 = time.perf_counter()
                    if i >= WARMUP:
                        begin.append(t1 - t0)
                        predict.append(t2 - t1)
            breakdown[predictor.name] = {"begin_ms": median_ms(begin), "predict_800_ms": median_ms(predict)}
        out["predictor_ms"] = breakdown
        out["nar_rollout_ms_by_size"] = nar_sizes(planners["mppi-nar"].core, obs, args.repeats)
    if args.episodes:
        out["in_episode"] = in_episode(MAIN, args.episodes, source)
    print(json.dumps(out, indent=2))


def in_episode(names: tuple[str, ...], count: int, source: str) -> dict[str, object]:
    """Plan times inside `count` bench episodes per planner (module docstring), or why not."""
    data = os.environ.get("TWIN_DATA")
    if not data:
        return {"skipped": "TWIN_DATA is not set"}
    if not source.startswith("shipped"):
        return {"skipped": "no shipped weights: bench episodes use them"}
    from twin.bench import episodes, picks, windows

    test = windows.univ_windows(Path(data))
    chosen = test[:: max(1, len(test) // count)][:count]
    calls: dict[str, list[float]] = {name: [] for name in names}
    for window in chosen:
        ped = picks.pick(window, 0, 0)
        for name in names:
            built = episodes.build(window, ped, name, {}, tangible=False, seed=0, data_dir=Path(data))
            calls[name].extend(built.episode.run().plan_ms)
    median = {name: statistics.median(times) for name, times in calls.items()}
    return {
        "windows": [f"{w.file}@{w.start_frame}" for w in chosen],
        "plan_calls": {name: len(times) for name, times in calls.items()},
        "plan_ms_median": median,
        "ratio_over_mppi": {name: median[name] / median["mppi"] for name in names if name != "mppi"},
    }


def nar_sizes(core, obs, repeats: int) -> dict[str, float]:
    """The NAR best-response rollout alone (800 plans, the benchmark scene) for fresh models of other
    widths (LSTM hidden / pooling width; speed does not depend on the weights' values): where the
    time goes as the model shrinks. One thread; medians over `repeats` calls, sizes interleaved."""
    problem = core.prepare(obs)
    plans = core.dynamics.rollout(problem.start, torch.zeros(800, 12, 2))[..., :2]
    scene_hist, scene_valid = learned.joint_history(problem.scene)
    a = scene_hist.shape[0]
    fixed = plans.new_zeros(800, 12, a, 2)
    fixed[:, :, 0] = plans
    mask = torch.zeros(a, dtype=torch.bool)
    mask[0] = True
    goals = core.predictor.goals
    runs = {}
    with torch.random.fork_rng(devices=[]), torch_threads(1), torch.no_grad():
        torch.manual_seed(0)
        for hidden, pool in ((32, 32), (16, 16), (8, 8), (4, 4)):
            model = NAR(NARConfig(hidden=hidden, pool=pool)).eval()
            runs[f"hidden {hidden} pool {pool}"] = (model, model.encode_scene(scene_hist, scene_valid))
        times: dict[str, list[float]] = {name: [] for name in runs}
        for i in range(WARMUP + repeats):
            for name, (model, scene) in runs.items():
                t0 = time.perf_counter()
                model.rollout(scene, goals, 800, 12, None, fixed, mask)
                if i >= WARMUP:
                    times[name].append(time.perf_counter() - t0)
    return {name: median_ms(t) for name, t in times.items()}


if __name__ == "__main__":
    main()
