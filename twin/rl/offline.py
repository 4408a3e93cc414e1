"""Offline RL data: transitions built from the recorded people, each replaced person acting as the agent,
as the authors built theirs (`get_dataset(agent='human')` in human_maze_gym/social_nav_env.py, GitHub
Mirorrn/Navigating-the-Human-Maze).

For every pick (window, candidate) of the training splits, the person walks their own recorded track from
the takeover (step 7) to their goal (step 56), and at every 0.4 s step the state is what `twin.gym` would
observe had the robot been there: `twin.observe.ObservationBuilder`, the one builder of observations, over
the bench's own replay of everyone else (`twin.bench.episodes.scenario`), the person's earlier positions as
the robot's past, then `planner.rlstate.state`. No physics runs: the person is no robot, so:

- pose: the person's position, heading the direction of their last step (the takeover's rule: a step
  without motion keeps the direction before it, and before any, the takeover's heading); between samples
  (the builder observes every control step) the straight line between them;
- measured velocity: the last step's length / 0.4 s and the change of its direction / 0.4 s, clipped to
  the robot's limits (a robot cannot be observed faster than it can go);
- action: the next step as a unicycle command, (v / v_max, w / w_max) clipped to [-1, 1] (the authors'
  `actionXYtoROT`: length / dt and the change of direction / dt; faster walkers are clipped);
- reward and ends: `twin.gym.reward` and the environment's rules, checked at every control step as the
  environment checks them: the goal within the authors' 0.5 m (`twin.bench.episodes.GOAL_TOLERANCE_M`,
  the trainers' environment's), a person's centre within 0.21 m (the paper's collision, ending the
  episode as the authors' coll_done). A step that ends within its 0.4 s ends there, with that state.
  A person always reaches their own goal by step 56, so no episode times out.
- the environment's step: `twin.gym.STEPS_PER_ACTION` control steps of the scenario's period.

`mirror=True` adds every transition reflected in the agent's x axis (`planner.rlstate.mirrored`), the
scene mirror image: as likely a crowd, and twice the data.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from planner import rlstate
from twin import gym as twin_gym
from twin import people as people_mod
from twin.bench import episodes, windows
from twin.observe import ObservationBuilder

SPLITS = ("tune", "tune-dense")  # the training recordings (never the test), alone and superposed
# ETH and HOTEL are univ's training recordings too (planner/weights/README.md); replayed bare here
EXTRA_FILES = ("eth/test/biwi_eth.txt", "hotel/test/biwi_hotel.txt")
CONTROL_STEPS_PER_ACTION = twin_gym.STEPS_PER_ACTION


@dataclass
class Transitions:
    """Flat states (N, D) float32, actions (N, 2) in [-1, 1], rewards (N,), terminals (N,) bool (every
    episode ends in a terminal: goal or collision), and per transition the episode it belongs to."""

    observations: np.ndarray
    actions: np.ndarray
    rewards: np.ndarray
    terminals: np.ndarray
    episode: np.ndarray
    ends: dict[str, int]


def training_picks(data_dir: Path) -> list[tuple[windows.Window, int]]:
    """Every (window, candidate) of the training splits and files, in a fixed order."""
    ws = [w for split in SPLITS for w in windows.split_windows(data_dir, split)]
    ws += [w for f in EXTRA_FILES for w in windows.file_windows(data_dir, f, 1)]
    return [(w, int(p)) for w in ws for p in w.candidates]


class _Walker:
    """The replaced person as the builder's robot: `pose()` and `velocity()` at control step `j` after the
    takeover. `xy` (K, 2) are their positions 0.4 s apart from step 5 (`FIRST`), so that the takeover
    (index 2) has the two steps before it that its measured turn rate needs."""

    FIRST = windows.TAKEOVER_STEP - 2

    def __init__(self, xy: np.ndarray, limits: np.ndarray, takeover_yaw_rad: float) -> None:
        self.xy, self.limits = xy, limits
        d = np.diff(xy, axis=0)
        heading = np.zeros(len(d))
        # a step without motion keeps the direction before it; before the first, the takeover's heading
        # (its own rule: the last observed move, else toward the goal), so that a person standing at the
        # takeover starts in the frame and with the turn rate (0) the environment's robot starts with
        for i, s in enumerate(d):
            heading[i] = math.atan2(s[1], s[0]) if np.hypot(*s) > 0 else (heading[i - 1] if i else takeover_yaw_rad)
        self.heading = heading  # heading[k]: the direction of the step from k to k + 1
        self.j = 0

    def _sample(self) -> tuple[int, int]:
        k, f = divmod(self.j, CONTROL_STEPS_PER_ACTION)
        return k + windows.TAKEOVER_STEP - self.FIRST, f

    def pose(self) -> np.ndarray:
        k, f = self._sample()
        if f == 0:  # at a sample: heading along the step that arrived there
            return np.array([*self.xy[k], self.heading[k - 1]])
        xy = self.xy[k] + (self.xy[k + 1] - self.xy[k]) * f / CONTROL_STEPS_PER_ACTION
        return np.array([*xy, self.heading[k]])

    def velocity(self) -> np.ndarray:
        """The step that arrived at the last sample, within the robot's limits."""
        k, _ = self._sample()
        return np.clip(self.command(k - 1), [0.0, -self.limits[1]], self.limits)

    def command(self, k: int) -> np.ndarray:
        """(v, w) of the step from sample k to k + 1, turning from step k - 1's direction (m/s, rad/s)."""
        v = float(np.hypot(*(self.xy[k + 1] - self.xy[k]))) / windows.STEP_S
        return np.array([v, math.remainder(self.heading[k] - self.heading[k - 1], 2 * math.pi) / windows.STEP_S])

    def action(self) -> np.ndarray:
        """The next step as the environment's normalised action."""
        k, _ = self._sample()
        return np.clip(self.command(k) / self.limits, -1.0, 1.0)


class _NoLidar:
    """The builder's lidar: the RL state reads no scan."""

    angles_in_base_rad = np.zeros(0)
    origin_base = np.zeros(2)


def pick_transitions(
    data_dir: Path, window: windows.Window, ped: int, people: int = 5, radius_m: float = 5.0
) -> tuple[list[dict[str, np.ndarray]], np.ndarray, np.ndarray, np.ndarray, str]:
    """One person's episode: states, actions (K, 2), rewards (K,), terminals (K,) and how it ended."""
    tracks = windows.recording_tracks(data_dir, window.file)
    take = episodes.takeover(window, ped, tracks)
    sc = episodes.scenario(window, take, "constant", {}, tangible=False, seed=0, first_frame=tracks.first_frame)
    where = data_dir / windows.recording_files(window.file)[0]
    replay = people_mod.replay_of(sc, where, data_dir, tracks)
    limits = np.array([sc.robot.limits.v_max_mps, sc.robot.limits.w_max_radps])
    walker = _Walker(take.steps_xy[_Walker.FIRST :], limits, take.yaw_rad)
    builder = ObservationBuilder(sc, walker, _NoLidar(), replay, 0.0, take.robot_past)  # no robot radius read
    start, goal = take.start_xy, take.goal_xy
    states, actions, rewards, terminals = [], [], [], []
    end, scan = "goal", np.zeros(0)
    for j in range((windows.GOAL_STEP - windows.TAKEOVER_STEP) * CONTROL_STEPS_PER_ACTION + 1):
        walker.j = j  # the builder records every control step (the robot's history)
        obs = builder.observe(j * sc.physics.control_period_s, scan)
        ended = None
        if j:  # the environment's end checks, at every control step of an action
            if twin_gym.collided(obs):
                ended = "collision"
            elif np.linalg.norm(obs.pose_world[:2] - goal) < episodes.GOAL_TOLERANCE_M:
                ended = "goal"
        if ended is None and j % CONTROL_STEPS_PER_ACTION:
            continue
        if j:  # the step that arrived here
            rewards.append(twin_gym.reward(obs, start, goal, ended))
            terminals.append(ended is not None)
            if ended is not None:
                end = ended
                break
        states.append(rlstate.state(obs, people, radius_m))
        actions.append(walker.action())
    return states, np.asarray(actions), np.asarray(rewards), np.asarray(terminals), end


def human_transitions(
    data_dir: Path,
    mirror: bool = True,
    progress: bool = True,
    people: int = 5,
    radius_m: float = 5.0,
    picks: list[tuple[windows.Window, int]] | None = None,
) -> Transitions:
    """Every training pick's episode (`picks`, default `training_picks`), flattened; with `mirror`, each
    twice (episode 2i the pick's, 2i + 1 its mirror image)."""
    from tqdm import tqdm

    data_dir = Path(data_dir).resolve()
    obs, act, rew, term, ep = [], [], [], [], []
    ends: dict[str, int] = {}
    picks = training_picks(data_dir) if picks is None else picks
    for i, (window, ped) in enumerate(tqdm(picks, desc="human transitions", unit="pick", disable=not progress)):
        states, actions, rewards, terminals, end = pick_transitions(data_dir, window, ped, people, radius_m)
        ends[end] = ends.get(end, 0) + 1
        versions = [(states, actions)]
        if mirror:
            versions.append(([rlstate.mirrored(s) for s in states], actions * np.array([1.0, -1.0])))
        for j, (ss, aa) in enumerate(versions):
            obs.append(np.stack([rlstate.flat(s) for s in ss]))
            act.append(aa.astype(np.float32))
            rew.append(rewards.astype(np.float32))
            term.append(terminals)
            ep.append(np.full(len(ss), (2 if mirror else 1) * i + j))
    return Transitions(
        np.concatenate(obs), np.concatenate(act), np.concatenate(rew), np.concatenate(term), np.concatenate(ep), ends
    )
