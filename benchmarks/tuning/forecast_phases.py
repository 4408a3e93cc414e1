"""How well each forecast does at each phase of the replay's 0.4 s steps, on the tuning recordings.

The twin replays people along straight lines between the dataset's samples, 0.4 s apart, and plans
every 0.1 s, so a planning instant falls at a sample (phase 0) or 0.1, 0.2, 0.3 s after one. The
forecasts compared, each over 12 steps of 0.4 s from the instant t, against the replay:
- `cv_leaving`: constant velocity with the replay's own velocity at t, which at a sample is the
  segment leaving it: the next 0.4 s of the recording (what observations carried before they were
  given the tracked velocity);
- `cv_tracked`: constant velocity with the velocity observations carry now: at a sample the
  segment arriving there, between samples the current one (what a tracker that differentiates the
  last 0.1 s of motion measures; `twin.people.PeopleReplay.states`);
- `cv_history`: constant velocity from the last 0.4 s of the history, the displacement the models see;
- `niar`: a NIAR (`--weights`, default the shipped one), goal-free, most likely (z = 0), on the 8
  history samples t - 0.4 k of everyone on stage (its neighbours the 5 nearest within 5 m, as in
  training), and, for a NIAR with `velocity_input`, their tracked velocities.
Scored: in each 0.4 s step, the people on stage over the whole history, at t - 0.1 s and over the
whole horizon at all four of its phases (the same people at every phase). ADE in m, means per phase
and over all. Files must be on 0.4 s steps (not biwi_eth).
Prints one JSON object (benchmarks/tuning/forecast_phases.json).
Run: `TWIN_DATA=... .venv/bin/python benchmarks/tuning/forecast_phases.py [--stride N] [--weights PATH]`.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from planner.learned import default_weights  # noqa: E402
from planner.models.niar import NIAR  # noqa: E402
from planner.tracks import read_tracks, seconds_per_step  # noqa: E402
from twin import scenario  # noqa: E402
from twin.bench.windows import TUNE_FILES  # noqa: E402
from twin.people import PeopleReplay  # noqa: E402

OBS, HORIZON, STEP_S, CONTROL_S = 8, 12, 0.4, 0.1
FORECASTS = ("cv_leaving", "cv_tracked", "cv_history", "niar")


def file_errors(path: Path, niar: NIAR, stride: int) -> dict[str, list[list[float]]]:
    """Per forecast, per phase (0..3), the ADE of every scored (instant, person): in each 0.4 s step,
    the same people at all four phases, so that the phases compare like with like."""
    sps = seconds_per_step(path)
    if sps != STEP_S:
        raise ValueError(f"{path}: {sps} s per step; the phases are of {STEP_S} s steps")
    tracks = read_tracks(path)
    span = (tracks.last_frame - tracks.first_frame) / tracks.frame_step * sps
    replay = PeopleReplay(tracks, seconds_per_step=sps, start_s=0.0, duration_s=span)
    past = -STEP_S * np.arange(OBS - 1, -1, -1)
    ahead = STEP_S * np.arange(1, HORIZON + 1)
    errors = {k: [[] for _ in range(4)] for k in FORECASTS}
    block = 0
    while (OBS - 1) * STEP_S + (block + 1) * STEP_S + HORIZON * STEP_S <= span:
        instants = []
        for phase in range(4):
            t = (OBS - 1) * STEP_S + block * STEP_S + phase * CONTROL_S
            xy, _, seen = replay.states(t + past)  # (O, P, 2) positions and visibility
            future, _, future_seen = replay.states(t + ahead)
            before = replay.states(np.array([t - CONTROL_S]))[2][0]
            scorable = seen.all(0) & before & future_seen.all(0)
            instants.append((t, xy, seen, future, scorable))
        scored = np.logical_and.reduce([i[4] for i in instants])  # (P,) at every phase of this step
        for phase, (t, xy, seen, future, _) in enumerate(instants):
            on = np.flatnonzero(seen[-1])
            if not scored.any():
                break
            hist = torch.tensor(np.where(seen[:, on, None], xy[:, on], 0.0).transpose(1, 0, 2), dtype=torch.float32)
            vel_tracked = replay.states(np.array([t]))[1][0]
            with torch.no_grad():
                velocity = torch.tensor(vel_tracked[on], dtype=torch.float32)
                scene = niar.encode_scene(hist, torch.tensor(seen[:, on].T), velocity=velocity)
                mode, _ = niar.sample_scene(scene, None, torch.zeros(1, HORIZON, len(on), 2))
            mode = mode[0].numpy().transpose(1, 0, 2)  # (A, T, 2), rows as `on`
            vel_leaving = replay.state(t).vel
            for a, p in enumerate(on):
                if not scored[p]:
                    continue
                now, truth = xy[-1, p], future[:, p]
                forecasts = {
                    "cv_leaving": now + vel_leaving[p] * ahead[:, None],
                    "cv_tracked": now + vel_tracked[p] * ahead[:, None],
                    "cv_history": now + (now - xy[-2, p]) / STEP_S * ahead[:, None],
                    "niar": mode[a],
                }
                for name, f in forecasts.items():
                    errors[name][phase].append(float(np.linalg.norm(f - truth, axis=1).mean()))
        block += stride
    return errors


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stride", type=int, default=2, help="every N-th 0.4 s step of each file (default 2)")
    parser.add_argument("--weights", type=Path, default=None, help="NIAR weights (default: the shipped ones)")
    args = parser.parse_args()
    data = scenario.data_dir_of(None)
    if data is None:
        sys.exit("forecast_phases.py needs TWIN_DATA (the ETH/UCY directory)")
    torch.set_num_threads(1)
    weights = args.weights or default_weights("niar")
    niar = NIAR.load(weights)
    total = {k: [[] for _ in range(4)] for k in FORECASTS}
    shown = weights.resolve().relative_to(REPO) if weights.resolve().is_relative_to(REPO) else weights
    out: dict[str, object] = {"stride": args.stride, "weights": str(shown), "files": {}}
    for rel in TUNE_FILES:
        errors = file_errors(data / rel, niar, args.stride)
        out["files"][rel] = {  # type: ignore[index]
            "scored_per_phase": [len(v) for v in errors["niar"]],
            **{k: _summary(v) for k, v in errors.items()},
        }
        for k in FORECASTS:
            for phase in range(4):
                total[k][phase] += errors[k][phase]
    out["all"] = {"scored_per_phase": [len(v) for v in total["niar"]], **{k: _summary(v) for k, v in total.items()}}
    print(json.dumps(out, indent=2))


def _summary(per_phase: list[list[float]]) -> dict[str, object]:
    return {
        "ade_m_by_phase": [round(float(np.mean(v)), 4) if v else None for v in per_phase],
        "ade_m": round(float(np.mean(sum(per_phase, []))), 4),
    }


if __name__ == "__main__":
    main()
