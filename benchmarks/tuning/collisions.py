"""What the paper-rule collisions of a bench are made of: who closed the gap, from where, and whether
the replaced person was as close to that person in the recording.

For every row of a results file with a coll<0.21 (a centre distance < 0.2 m at a 0.4 s instant after
the takeover), the episode is run again (episodes are deterministic; a re-run that does not collide at
the same instant is counted apart) and, at the first such instant, the nearest person is examined:
- closing speed (m/s) into the gap, split into the person's part (their velocity towards the robot)
  and the robot's part (its velocity towards the person), each over the last 0.1 s control step;
- bearing of the person from the robot's heading (0 ahead, 180 behind), in degrees;
- the robot's speed;
- `human_as_close`: the replaced person's recorded position at that instant was within 0.2 m of the
  same person too (the recording's own pair: people walking together).
Also, over every row that started (no re-run): `human_coll21`, how often the replaced person's own
recorded path came within 0.2 m of someone at those instants up to their goal step (the authors'
evaluation applied to the human), the rate a robot that walked exactly as the person did would score.

Prints one JSON object. Run: `TWIN_DATA=... .venv/bin/python benchmarks/tuning/collisions.py RESULTS.jsonl`.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from twin import scenario  # noqa: E402
from twin.bench import episodes, runner, windows  # noqa: E402
from twin.bench.metrics import COLLISION_M, Recorder  # noqa: E402

STEP_S = windows.STEP_S
CONTROL_S = 0.1


def human_collides(data: Path, window: windows.Window, ped_id: int) -> bool:
    """Whether the replaced person's recorded path is within 0.2 m of anyone at an instant after the
    takeover, up to the goal step (the authors' rule, applied to the recording)."""
    tracks = windows.recording_tracks(data, window.file)
    step = tracks.frame_step
    frames = window.observed_end_frame + step * np.arange(1, windows.GOAL_STEP - windows.TAKEOVER_STEP + 1)
    me = tracks.track(ped_id)
    mine = me.xy[np.searchsorted(me.frames, frames)]
    for t in tracks.tracks:
        if t.ped_id == ped_id:
            continue
        k = np.searchsorted(t.frames, frames)
        ok = (k < len(t.frames)) & (t.frames[np.minimum(k, len(t.frames) - 1)] == frames)
        if ok.any() and np.min(np.hypot(*(t.xy[k[ok]] - mine[ok]).T)) < COLLISION_M[0]:
            return True
    return False


def anatomy(data: Path, by_key: dict[tuple[str, int], windows.Window], row: dict) -> dict | None:
    """The first paper-rule collision of the row's episode, re-run; None if the re-run has none."""
    window = by_key[(row["file"], row["start_frame"])]
    be = episodes.from_row(row, data, by_key)
    rec = Recorder()
    yaw: list[float] = []
    be.episode.run(step_observers=(rec, lambda view: yaw.append(float(view.observation.pose_world[2]))))
    t = np.array(rec.t_s)
    near = np.array(rec.nearest_m)
    instant = (np.abs(t / STEP_S - np.round(t / STEP_S)) < 1e-6) & (t > STEP_S / 2)
    hits = np.flatnonzero(instant & (near < COLLISION_M[0]))
    if hits.size == 0 or hits[0] == 0:
        return None
    k = int(hits[0])
    robot, before = rec.xy[k], rec.xy[k - 1]
    people, people_before = rec.people_xy[k], rec.people_xy[k - 1]
    j = int(np.nanargmin(np.hypot(*(people - robot).T)))
    gap = people[j] - robot
    u = gap / np.hypot(*gap)
    v_robot = (robot - before) / CONTROL_S
    v_person = (people[j] - people_before[j]) / CONTROL_S
    bearing = math.degrees(abs(math.remainder(math.atan2(u[1], u[0]) - yaw[k], 2 * math.pi)))
    tracks = windows.recording_tracks(data, window.file)
    frame = window.observed_end_frame + round(t[k] / STEP_S) * tracks.frame_step
    me = tracks.track(row["ped_id"])
    human = me.xy[np.searchsorted(me.frames, frame)] if frame in me.frames else None
    return {
        "t_s": float(t[k]),
        "closing_person_mps": float(-(v_person @ u)),
        "closing_robot_mps": float(v_robot @ u),
        "bearing_deg": bearing,
        "robot_speed_mps": float(np.hypot(*v_robot)),
        "human_as_close": human is not None and float(np.hypot(*(people[j] - human))) < COLLISION_M[0],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path)
    args = parser.parse_args()
    data = scenario.data_dir_of(None)
    if data is None:
        sys.exit("collisions.py needs TWIN_DATA (the ETH/UCY directory)")
    rows = [r for r in runner.read_rows(args.results) if r["status"] == "ok"]
    by_key = windows.by_key(data, {r["split"] for r in rows})
    found, missed = [], 0
    for row in rows:
        if row["coll21_instants"]:
            a = anatomy(data, by_key, row)
            if a is None:
                missed += 1
            else:
                found.append(a)
    human = [human_collides(data, by_key[(r["file"], r["start_frame"])], r["ped_id"]) for r in rows]

    def share(pred) -> float:
        return round(100.0 * sum(1 for a in found if pred(a)) / max(len(found), 1), 1)

    def median(key: str) -> float | None:
        values = [a[key] for a in found if math.isfinite(a[key])]  # a person who just appeared has no velocity
        return round(float(np.median(values)), 3) if values else None

    keys = ("t_s", "closing_person_mps", "closing_robot_mps", "bearing_deg", "robot_speed_mps")

    out = {
        "results": str(args.results),
        "episodes": len(rows),
        "coll21_episodes": len(found) + missed,
        "rerun_without_that_collision": missed,
        "human_coll21_pct": round(100.0 * sum(human) / max(len(rows), 1), 1),
        "of_the_collisions_pct": {
            "person_closed_more_than_robot": share(lambda a: a["closing_person_mps"] > a["closing_robot_mps"]),
            "robot_closing_in": share(lambda a: a["closing_robot_mps"] > 0.05),
            "from_behind_bearing_over_90": share(lambda a: a["bearing_deg"] > 90),
            "from_the_side_or_behind_over_45": share(lambda a: a["bearing_deg"] > 45),
            "robot_slower_than_0.15_mps": share(lambda a: a["robot_speed_mps"] < 0.15),
            "human_as_close_in_the_recording": share(lambda a: a["human_as_close"]),
        },
        "medians": {k: median(k) for k in keys},
    }
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
