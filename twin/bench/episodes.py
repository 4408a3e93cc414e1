"""The takeover: one (window, picked person) as a twin scenario and a built episode.

The robot replaces the picked person at the window's last observed step (step 7): episode time 0 is
that instant, the replay starts there (`people.start_s` is the takeover's dataset time), and the other
people's observed past comes from the replay at negative episode times, as the observation's history
asks for it. The picked person is not replayed (`people.exclude_ids`); their later states are never
observed.

- History: the robot's own observed past before t = 0 is the person's positions at steps 0..6
  (`twin.observe.RobotPast`); from t = 0 on it is the robot's odometry.
- Start: the person's position at step 7, heading the direction of their last observed step (p7 - p6),
  moving at |p7 - p6| / 0.4 s and turning at the wrapped change of that direction from the step before
  (p6 - p5) / 0.4 s, both clipped to the robot's limits: the authors' takeover (README.md, "For the
  takeover"), from the observed steps only (the replay's own velocity at a sample is the step after it).
- Goal: the person's position at step 56, 49 steps = 19.6 s after the takeover.
- Goal tolerance: the episode runs to the twin's 0.3 m (`TWIN_GOAL_TOLERANCE_M`); the authors' 0.5 m
  (`GOAL_TOLERANCE_M`) is evaluated by `twin.bench.metrics` on the record up to the first step within
  it, which continuing cannot change (nothing before that step depends on what comes after).
- Timeout: `TIMEOUT_S` = 26.8 s, the authors' code (67 steps from step 7 to step 74). The paper's text
  gives 16.4 s + 8 s = 24.4 s (`PAPER_TIMEOUT_S`); being shorter it is computable from the same record.
- People are intangible by default (the paper's centre-distance metrics need it); a start overlapping
  a person then counts as a collision at t = 0.
- Obstacles: none, as in the paper, except on a split with `scenes` (`windows.SPLITS`), where the
  episode's `scene` is its recording's (`twin.scenes`). A goal the robot cannot come within the
  tolerance of there (a person who walked along a wall) is `GoalInObstacle`: the pick cannot start.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from twin import scenario as scenario_mod
from twin import scenes as scenes_mod
from twin import yamlsrc
from twin.bench.windows import GOAL_STEP, SPLITS, STEP_S, TAKEOVER_STEP, Window, recording_files, recording_tracks
from twin.episode import Episode
from twin.observe import RobotPast
from twin.people import TrackSet
from twin.world import World
from twin.world import build as world_build

GOAL_TOLERANCE_M = 0.5  # the authors' (social_nav_env.py:103, set_scene_mode_long), strict <
TWIN_GOAL_TOLERANCE_M = 0.3  # the twin's default goal tolerance; the episode runs to this one
TIMEOUT_STEPS = 67  # the authors' code: from step 7 to step 74 (social_nav_env.py:353-362)
TIMEOUT_S = TIMEOUT_STEPS * STEP_S  # 26.8 s after the takeover
PAPER_TIMEOUT_S = 16.4 + 8.0  # the paper's text, 61 steps


class GoalInObstacle(ValueError):
    """The picked person's goal is out of the robot's reach among the scene's obstacles (the message says why)."""


@dataclass(frozen=True)
class Takeover:
    """What the robot takes over from the picked person (world frame = the data file's frame)."""

    ped_id: int
    observed_xy: np.ndarray  # (8, 2) the person's positions at steps 0..7, the last one the start
    yaw_rad: float  # direction of p7 - p6
    speed_mps: float  # |p7 - p6| / 0.4 s, before clipping
    yaw_rate_radps: float  # wrapped change of direction from p6 - p5 to p7 - p6, / 0.4 s, before clipping
    goal_xy: np.ndarray  # (2,) the person's position at step 56
    person_path_m: float  # sum of the person's step lengths from step 7 to step 56 (FB's reference)
    steps_xy: np.ndarray  # (57, 2) the person's positions at steps 0..56 (the offline RL data walks them)

    @property
    def start_xy(self) -> np.ndarray:
        return self.observed_xy[-1]

    @property
    def robot_past(self) -> RobotPast:
        """The robot's observed history before t = 0: the person's observed steps before the takeover."""
        return RobotPast(self.observed_xy[:-1], STEP_S)


def _person(tracks: TrackSet, ped_id: int, frames: np.ndarray) -> np.ndarray:
    """(len(frames), 2) positions of `ped_id` at those frames (all must be samples of the track)."""
    track = next((t for t in tracks.tracks if t.ped_id == ped_id), None)
    if track is None:
        raise ValueError(f"{tracks.name}: ped {ped_id} is not in the recording")
    index = np.searchsorted(track.frames, frames)
    if (index >= len(track.frames)).any() or not np.array_equal(
        track.frames[np.minimum(index, len(track.frames) - 1)], frames
    ):
        raise ValueError(f"{tracks.name}: ped {ped_id} is not present at every frame {frames[0]}..{frames[-1]}")
    return track.xy[index]


def _direction(d: np.ndarray) -> float | None:
    return math.atan2(d[1], d[0]) if np.hypot(*d) > 0 else None


def takeover(window: Window, ped_id: int, tracks: TrackSet) -> Takeover:
    """The picked person's state at the takeover, their goal and their path (steps 0..56 of the window)."""
    if ped_id not in window.candidates:
        raise ValueError(
            f"{window.file} frame {window.start_frame}: ped {ped_id} is not a candidate {list(window.candidates)}"
        )
    step = tracks.frame_step
    xy = _person(tracks, ped_id, window.start_frame + step * np.arange(GOAL_STEP + 1))
    observed = xy[: TAKEOVER_STEP + 1]
    steps = np.diff(observed, axis=0)  # (7, 2) the observed steps, the last one arriving at the start
    # a person standing at the takeover keeps the direction of their last observed move
    moves = [h for h in (_direction(d) for d in steps) if h is not None]
    yaw = moves[-1] if moves else _direction(xy[GOAL_STEP] - observed[-1]) or 0.0
    last, before = _direction(steps[-1]), _direction(steps[-2])
    turn = 0.0 if last is None or before is None else math.remainder(last - before, 2 * math.pi)
    return Takeover(
        ped_id=int(ped_id),
        observed_xy=observed,
        yaw_rad=float(yaw),
        speed_mps=float(np.hypot(*steps[-1]) / STEP_S),
        yaw_rate_radps=turn / STEP_S,
        goal_xy=xy[GOAL_STEP].copy(),
        person_path_m=float(np.hypot(*np.diff(xy[TAKEOVER_STEP:], axis=0).T).sum()),
        steps_xy=xy,
    )


def scenario(
    window: Window,
    take: Takeover,
    planner: str,
    params: dict[str, Any],
    *,
    tangible: bool,
    seed: int,
    first_frame: int,
    timeout_s: float = TIMEOUT_S,
    scenes: bool = False,
) -> scenario_mod.Scenario:
    """The episode as a validated scenario (the schema's checks apply; errors name the window).

    `first_frame` is the data file's first frame id (dataset time 0); `timeout_s` a whole number of
    control periods (shorter ones are for tests and quick looks); `scenes`: among the recording's
    obstacles (its `scene`, resolved when the episode is built).
    """
    limits = scenario_mod.Limits()
    v = min(max(take.speed_mps, max(limits.v_min_mps, 0.0)), limits.v_max_mps)
    w = min(max(take.yaw_rate_radps, -limits.w_max_radps), limits.w_max_radps)
    step = (window.observed_end_frame - window.start_frame) // TAKEOVER_STEP
    files = recording_files(window.file)
    stem = Path(files[0]).stem if len(files) == 1 else "superposed"
    doc = {
        "version": 1,
        "name": f"bench_{stem}_{window.start_frame}_ped{take.ped_id}",
        "description": f"{window.file} window at frame {window.start_frame}, ped {take.ped_id} replaced",
        "seed": int(seed),
        "timeout_s": round(float(timeout_s), 9),
        "robot": {
            "start": {
                "x": float(take.start_xy[0]),
                "y": float(take.start_xy[1]),
                "yaw_rad": take.yaw_rad,
                "v_mps": v,
                "w_radps": w,
            }
        },
        "goal": {"x": float(take.goal_xy[0]), "y": float(take.goal_xy[1]), "tolerance_m": TWIN_GOAL_TOLERANCE_M},
        "people": {
            "dataset": files[0] if len(files) == 1 else files,
            "seconds_per_step": STEP_S,
            "start_s": (window.observed_end_frame - first_frame) / step * STEP_S,
            "exclude_ids": (take.ped_id,),
            "tangible": bool(tangible),
            "body": "capsule",  # the paper's person (a disc for the lidar and the contacts), as Table 1 ran
        },
        "planner": {"name": planner, "params": dict(params)},
    }
    if scenes:
        doc["scene"] = scenes_mod.scene_of(window.file)
    where = Path(f"<bench {window.file} frame {window.start_frame} ped {take.ped_id}>")
    return scenario_mod.validate(yamlsrc.Located(where, doc, {}, {}))


@dataclass
class BenchEpisode:
    """A built bench episode and what it replaces."""

    window: Window
    takeover: Takeover
    scenario: scenario_mod.Scenario
    episode: Episode


def build(
    window: Window,
    ped_id: int,
    planner: str,
    params: dict[str, Any],
    *,
    tangible: bool,
    seed: int,
    data_dir: Path,
    timeout_s: float = TIMEOUT_S,
    scenes: bool = False,
    world_factory: Callable[[scenario_mod.Scenario, int], World] = world_build,
) -> BenchEpisode:
    """Read the window's recording (`windows.recording_tracks`, once per process), make the scenario and
    build its episode (`world_factory`: `twin.bench.worlds.WorldCache` to reuse compiled worlds).

    `scenes`: among the recording's obstacles; GoalInObstacle where the goal is out of reach there."""
    data_dir = Path(data_dir).resolve()
    tracks = recording_tracks(data_dir, window.file)
    take = takeover(window, ped_id, tracks)
    sc = scenario(
        window,
        take,
        planner,
        params,
        tangible=tangible,
        seed=seed,
        first_frame=tracks.first_frame,
        timeout_s=timeout_s,
        scenes=scenes,
    )
    where = data_dir / recording_files(window.file)[0]  # what errors name as the scenario's place
    try:
        episode = Episode.build(sc, where, data_dir, tracks, world_factory, take.robot_past)
    except scenario_mod.GoalOutOfReach as e:  # checked as any scenario's goal is, among the scene's obstacles
        raise GoalInObstacle(
            f"{window.file} frame {window.start_frame} ped {ped_id}: {'; '.join(e.problems)}"
        ) from None
    return BenchEpisode(window, take, sc, episode)


def from_row(row: dict[str, Any], data_dir: Path, windows_by_key: dict[tuple[str, int], Window]) -> BenchEpisode:
    """The episode a bench row was made from, built again: a row holds everything that made it (window,
    replaced person, planner and parameters, tangible, seed, timeout) and episodes are deterministic.
    `windows_by_key`: `windows.by_key` of the rows' splits."""
    return build(
        windows_by_key[(row["file"], row["start_frame"])],
        row["ped_id"],
        row["planner"],
        row["params"],
        tangible=row["tangible"],
        seed=row["seed"],
        data_dir=data_dir,
        timeout_s=row["timeout_s"],
        scenes=SPLITS[row["split"]].scenes,
    )
