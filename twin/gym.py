"""Gymnasium environments of the twin: the real episode loop (MuJoCo physics, replayed people, lidar)
driven by an agent's actions instead of a planner. Importing this module registers the ids.

    import gymnasium, twin.gym
    env = gymnasium.make("LoCoBotTwin/Scenario-v0", scenario="scenarios/default.yaml")
    env = gymnasium.make("LoCoBotTwin/UnivBench-v0", split="tune")   # the bench's takeovers; "test" to evaluate

One environment step is `steps_per_action` control steps (default 4: 0.4 s, the dataset's step and the
authors' RL step) with the action held, fewer where the task ends within it. The episode is
`twin.episode.Run`, the loop `twin run` uses, so for the same scenario and commands its metrics are
`twin run`'s (tests/test_gym.py); the returned observation is the state the step ended in. With
`goal_tolerance_m` the task ends within it while the episode's own metrics have not ended (their
`termination` None).

- **Action**: (2,) in [-1, 1]: v = a0 x v_max, w = a1 x w_max, then the robot's own limits (v_min = 0)
  and its acceleration limits (the dynamic window), as the protocol's step 5 demands.
- **Observation** (`Dict`): `robot` (4,): v, w measured, the goal in the robot frame (x forward, y
  left); `robot_history` (T, 2) and `robot_history_mask` (T,): the robot's own past positions in the
  robot frame (T = people.history_steps, 8, 0.4 s apart, index -1 now); `people` (N, T, 2) and
  `people_mask` (N, T): the `people` (default 5) nearest tracked people within `people_radius_m`
  (default 5 m) now, nearest first, their observed histories in the robot frame, zero where unknown
  (the paper's RL state; `planner.rlstate.state`, which the RL planners read too); `scan` (R,) with
  `lidar=True`: the ranges, range_max_m where nothing returned and 0 where a return was nearer than
  range_min_m.
- **Reward** (the authors', human_maze_gym/social_nav_env.py in GitHub Mirorrn/Navigating-the-Human-Maze,
  per environment step): progress 0.5 (1 - |p - g| / |s - g|) (s the start, g the goal), plus a risk
  term, the least of 0 and, over the people within 6 m, -1.5 (1 - sigmoid(6.8 (d - 0.4))) + 0.2, d the
  centre distance (negative within 0.68 m; the authors' takes the least over five slots, 0 for one
  farther than 6 m or empty, which is this whenever one of the five is). Where the task ends, instead:
  +20 at the goal (within `goal_tolerance_m`, default the scenario's goal.tolerance_m: 0.3 m in the
  bench's takeovers, the twin's; the authors' is 0.5 m, strict, which the bench's paper success counts
  and the RL trainers pass), -25 at a collision (`end_on_collision`) or tipped over, -77 at the timeout,
  0 at a physics error.
- **Ends**: `terminated` at the goal, a collision (a centre distance below 0.21 m, the paper's threshold,
  after the start: none is counted at the takeover instant, as in the authors' code; with
  `end_on_collision`, the default, as the authors trained), tipped over; `truncated` at the
  scenario's timeout (Gymnasium's time limit; the authors' code marks it done, so an algorithm that
  wants their reading treats it as terminal) or a physics error (no state of the task). `info` holds
  `t_s`, and at the end the episode's metrics (`twin run`'s metrics.json fields; undefined ones left
  out and `error` as a line, so vector environments can stack them) and `end` (goal, collision,
  tipped_over, timeout, physics_error). `end` says how the task ended: the metrics' own `termination`
  does not know the environment's collisions (None after one; "goal" where the step that collided also
  reached the goal, which `end` calls a collision), and they count a collision at t = 0, which the task
  does not.
- **reset()**: a start the physics refuses (the robot inside an obstacle, or a tangible person inside
  the robot) is drawn again where the environment drew it, and an error where the caller chose it.
- **render()**: `render_mode="rgb_array"`: the frame of the current step through the twin's renderer.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

import planner.api as papi
from planner import rlstate
from twin import episode as episode_mod
from twin import people as people_mod
from twin import scenario as scenario_mod
from twin.metrics import PAPER_COLLISION_M

PROGRESS_WEIGHT = 0.5
RISK_WEIGHT, RISK_OFFSET, RISK_SLOPE_PER_M, RISK_CENTRE_M, RISK_RANGE_M = -1.5, 0.2, 6.8, 0.4, 6.0
GOAL_REWARD, COLLISION_PENALTY, TIMEOUT_PENALTY = 20.0, -25.0, -77.0
# the step's reward where the task ends there: tipped over counts as a collision (people pushed the robot
# over); a physics error is no outcome of the task
END_REWARDS = {
    "goal": GOAL_REWARD,
    "collision": COLLISION_PENALTY,
    "tipped_over": COLLISION_PENALTY,
    "timeout": TIMEOUT_PENALTY,
    "physics_error": 0.0,
}
COLLISION_M = PAPER_COLLISION_M[0]  # 0.21 m between centres, the paper's (and the bench's) collision
MAX_DRAWS = 100
STEPS_PER_ACTION = 4  # control steps an action is held: 0.4 s at the default 0.1 s, the authors' RL step
_DEFAULT_HISTORY = scenario_mod.People.model_fields["history_steps"].default


def _flat(metrics: dict[str, Any]) -> dict[str, Any]:
    """The metrics as `info` carries them: the undefined ones (None) left out and the error as one line,
    so that vector environments can stack the infos of their sub-environments."""
    out = {k: v for k, v in metrics.items() if v is not None and k != "error"}
    error = metrics.get("error")
    if error is not None:
        out["error"] = f"{error['kind']}: {error['message']}"
    return out


class CannotStart(ValueError):
    """The drawn episode cannot be simulated from its start (the message says why)."""


def collided(obs: papi.Observation) -> bool:
    """A person's centre within COLLISION_M of the robot's, after the start (the authors count none at
    the takeover instant: a start beside someone is no collision)."""
    if obs.t_s <= 0:
        return False
    now = obs.people_valid[:, -1]
    d = np.linalg.norm(obs.people_xy_world[now, -1] - obs.pose_world[:2], axis=1)
    return bool(d.size and d.min() < COLLISION_M)


def reward(obs: papi.Observation, start_xy: np.ndarray, goal_xy: np.ndarray, end: str | None) -> float:
    """The authors' reward of a step that ended in `obs` (the module's docstring): `END_REWARDS[end]` where
    the task ended there, else progress plus the risk term. Also the offline trainers' (`twin.rl.offline`)."""
    if end in END_REWARDS:
        return END_REWARDS[end]
    start = float(np.linalg.norm(start_xy - goal_xy))
    progress = PROGRESS_WEIGHT * (1.0 - float(np.linalg.norm(obs.pose_world[:2] - goal_xy)) / start)
    now = obs.people_valid[:, -1]
    d = np.linalg.norm(obs.people_xy_world[now, -1] - obs.pose_world[:2], axis=1)
    d = d[d <= RISK_RANGE_M]
    risk = RISK_WEIGHT * (1.0 - 1.0 / (1.0 + np.exp(-RISK_SLOPE_PER_M * (d - RISK_CENTRE_M)))) + RISK_OFFSET
    return progress + min(0.0, float(risk.min(initial=0.0)))


class TwinEnv(gymnasium.Env):
    """The environment over episodes that subclasses build (`_build`); see the module's docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        *,
        steps_per_action: int = STEPS_PER_ACTION,
        people: int = 5,
        people_radius_m: float = 5.0,
        lidar: bool = False,
        end_on_collision: bool = True,
        goal_tolerance_m: float | None = None,
        render_mode: str | None = None,
        camera: str = "overview",
        width: int = 480,
        height: int = 360,
    ) -> None:
        if steps_per_action < 1:
            raise ValueError(f"steps_per_action must be >= 1, got {steps_per_action}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode {render_mode!r}: this environment renders rgb_array frames only")
        self.steps_per_action, self.people, self.people_radius_m = steps_per_action, people, people_radius_m
        if goal_tolerance_m is not None and not goal_tolerance_m > 0:
            raise ValueError(f"goal_tolerance_m must be > 0, got {goal_tolerance_m}")
        self.end_on_collision, self.render_mode = end_on_collision, render_mode
        self.goal_tolerance_m = goal_tolerance_m
        self._video_options = (camera, width, height)
        from twin.bench.worlds import WorldCache

        self._worlds = WorldCache(maxsize=8)  # compiled worlds reused across resets (bit-identical episodes)
        self._run: episode_mod.Run | None = None
        self._over = True  # the task has ended (the episode may still run on after a collision)
        self._video: Any = None
        self._snapshots: Any = None
        t, self.history_dt_s, lidar_settings, self._limits, control_period_s = self._settings()
        self.action_period_s = round(steps_per_action * control_period_s, 9)
        # a video of the environment's steps plays in real time
        self.metadata = {**self.metadata, "render_fps": 1.0 / (steps_per_action * control_period_s)}
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        space = {
            "robot": spaces.Box(-np.inf, np.inf, shape=(4,), dtype=np.float32),
            "robot_history": spaces.Box(-np.inf, np.inf, shape=(t, 2), dtype=np.float32),
            "robot_history_mask": spaces.MultiBinary(t),
            "people": spaces.Box(-np.inf, np.inf, shape=(people, t, 2), dtype=np.float32),
            "people_mask": spaces.MultiBinary((people, t)),
        }
        if lidar:
            space["scan"] = spaces.Box(0.0, lidar_settings.range_max_m, shape=(lidar_settings.beams,), dtype=np.float32)
        self.observation_space = spaces.Dict(space)

    # ---- what subclasses provide ----

    def _settings(self) -> tuple[int, float, scenario_mod.Lidar, scenario_mod.Limits, float]:
        """What every episode shares: the people's history length and spacing, the lidar, the robot's
        limits, the control period."""
        raise NotImplementedError

    def _build(self, seed: int, options: dict[str, Any]) -> episode_mod.Episode:
        """The next episode, from the environment's random generator (`self.np_random`) and `options`."""
        raise NotImplementedError

    # ---- the Gymnasium API ----

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict, dict]:
        super().reset(seed=seed)
        self._run, self._over = None, True  # the old episode is over, whatever this draw gives
        options = dict(options or {})
        for _ in range(MAX_DRAWS):
            try:
                episode = self._build(int(self.np_random.integers(0, 2**63 - 1)), options)
            except CannotStart as e:
                problem = str(e)
            else:
                observers: tuple = ()
                if self.render_mode == "rgb_array":
                    observers = (self._record_frame,)
                    self._start_video(episode)
                run = episode.start(step_observers=observers)
                if run.observation is not None:
                    break
                error = episode.metrics.summary()["error"]
                problem = f"{error['message']} ({error['kind']})"
            # a start the physics refuses (the robot inside an obstacle or a tangible person) or a goal out
            # of reach: drawn again where the draw was the environment's, else said
            if not self._redraws(options):
                raise CannotStart(f"this episode cannot start: {problem}")
        else:
            raise RuntimeError(f"{MAX_DRAWS} draws in a row could not start; the last: {problem}")
        if self.goal_tolerance_m is not None and self.goal_tolerance_m < episode.scenario.goal.tolerance_m:
            raise ValueError(  # before the episode is the environment's: a refused reset leaves none running
                f"goal_tolerance_m {self.goal_tolerance_m} m is below the scenario's goal.tolerance_m "
                f"({episode.scenario.goal.tolerance_m} m), where its episode ends first"
            )
        self._run, self._last_obs, self._over = run, run.observation, False
        self._start_xy = np.array([episode.scenario.robot.start.x, episode.scenario.robot.start.y])
        self._goal_xy = np.array([episode.scenario.goal.x, episode.scenario.goal.y])
        return self._observe(run.observation), {"t_s": 0.0}

    def step(self, action: np.ndarray) -> tuple[dict, float, bool, bool, dict]:
        run = self._run
        if run is None or self._over:
            raise RuntimeError("call reset() first: the episode has ended")
        a = np.asarray(action, dtype=np.float64).reshape(2)
        if not np.isfinite(a).all():
            raise ValueError(f"the action must be finite, got {a.tolist()}")
        a = np.clip(a, -1.0, 1.0)
        cmd = papi.Command(float(a[0]) * self._limits.v_max_mps, float(a[1]) * self._limits.w_max_radps)
        for _ in range(self.steps_per_action):
            run.act(cmd)
            if run.observation is not None:
                self._last_obs = run.observation  # after a physics error, the last state that was sound
            if self._end() is not None:
                break
        end = self._end()
        reward = self._reward(self._last_obs, end)
        info: dict[str, Any] = {"t_s": self._last_obs.t_s}
        if end is not None:
            info.update(_flat(run.episode.metrics.summary()), end=end)
            self._over = True
        terminated = end in ("goal", "collision", "tipped_over")
        truncated = end in ("timeout", "physics_error")
        return self._observe(self._last_obs), reward, terminated, truncated, info

    def _redraws(self, options: dict[str, Any]) -> bool:
        """Whether a start that cannot be simulated is drawn again (the environment chose it)."""
        return False

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if self._video is None:
            raise RuntimeError("call reset() first")
        run = self._run
        if run.observation is None:  # the episode has ended: its last control step
            return self._video.still()
        velocity = run.observation.velocity
        return self._video.still(self._snapshots(run.view(papi.Command(*velocity), papi.PlanInfo())))

    def close(self) -> None:
        if self._video is not None:
            self._video.renderer.close()
            self._video = None

    # ---- the parts ----

    def _end(self) -> str | None:
        """How the task ended at the current control step, if it did."""
        run = self._run
        if run.observation is None:  # a physics error (the run stops after an ending step's command)
            return run.done or "physics_error"
        if self.end_on_collision and collided(run.observation):
            return "collision"
        if self.goal_tolerance_m is not None:
            if np.linalg.norm(run.observation.pose_world[:2] - self._goal_xy) < self.goal_tolerance_m:
                return "goal"
        return run.ending

    def _reward(self, obs: papi.Observation, end: str | None) -> float:
        return reward(obs, self._start_xy, self._goal_xy, end)

    def _observe(self, obs: papi.Observation) -> dict[str, np.ndarray]:
        out = rlstate.state(obs, self.people, self.people_radius_m)
        if "scan" in self.observation_space.spaces:
            r = obs.scan_ranges_m
            scan = np.where(np.isfinite(r) & (r > 0), np.minimum(r, obs.scan_range_max_m), obs.scan_range_max_m)
            out["scan"] = np.where(np.isneginf(r), 0.0, scan).astype(np.float32)
        return out

    def _start_video(self, episode: episode_mod.Episode) -> None:
        from twin import gl, render

        gl.select_backend()
        self.close()
        camera, width, height = self._video_options
        options = render.VideoOptions(camera=camera, width=width, height=height)
        renderer = render.SceneRenderer(episode.world, episode.scenario, options, episode.people_ids)
        self._video = render.Video(renderer, None, f"{episode.scenario.name} (agent)")
        self._snapshots = render.Snapshots(episode.scenario.lidar_every)

    def _record_frame(self, view: episode_mod.StepView) -> None:
        self._video.record(self._snapshots(view))


class ScenarioEnv(TwinEnv):
    """`LoCoBotTwin/Scenario-v0`: episodes of one scenario file; `reset(seed)` seeds the lidar noise and
    the planner generators in place of the file's `seed` (the people are the file's)."""

    def __init__(self, scenario: str | Path, data_dir: str | Path | None = None, **kwargs: Any) -> None:
        from twin import scenes

        sc, self._path = scenario_mod.load(scenario)
        self._data_dir = scenario_mod.data_dir_of(Path(data_dir) if data_dir is not None else None)
        self._scenario = scenes.resolve(sc, self._path, self._data_dir)
        p = self._scenario.people
        # read once: every reset replays the same file
        self._tracks = (
            None
            if p is None
            else people_mod.read_recording(
                list(scenario_mod.people_paths(self._scenario, self._path, self._data_dir)), p.format
            )
        )
        super().__init__(**kwargs)

    def _settings(self) -> tuple[int, float, scenario_mod.Lidar, scenario_mod.Limits, float]:
        sc = self._scenario
        history = sc.people.history_steps if sc.people is not None else _DEFAULT_HISTORY
        return history, sc.history_dt_s, sc.lidar, sc.robot.limits, sc.physics.control_period_s

    def _build(self, seed: int, options: dict[str, Any]) -> episode_mod.Episode:
        if options:
            raise ValueError(f"unknown reset options {sorted(options)}: this environment takes none")
        sc = self._scenario.model_copy(update={"seed": seed})
        return episode_mod.Episode.build(sc, self._path, self._data_dir, self._tracks, world_factory=self._worlds)


class UnivBenchEnv(TwinEnv):
    """`LoCoBotTwin/UnivBench-v0`: the bench protocol's takeovers (`twin.bench`): the robot replaces a
    person at a window's takeover and walks to where they were 19.6 s later, people intangible, as
    the paper. `split`: "tune" (default; the training recordings ZARA and uni_examples, never the
    test), "tune-dense", "scenes" or "test" (the paper's 412 UNIV windows, to evaluate).
    `reset(seed)` draws a window and a candidate; `options={"window": i, "rep": r}` takes window i
    of the split and the bench's own pick for repetition r (`twin.bench.picks.pick` with the bench
    seed `options.get("bench_seed", 0)`) with the bench's episode seed: the episode a `twin bench` row
    ran (its metrics; the row's paper metrics are `twin.bench.metrics`')."""

    def __init__(
        self, split: str = "tune", data_dir: str | Path | None = None, tangible: bool = False, **kwargs: Any
    ) -> None:
        from twin.bench import windows

        if split not in windows.SPLITS:
            raise ValueError(f"split {split!r}: choose one of {', '.join(windows.SPLITS)}")
        given = scenario_mod.data_dir_of(Path(data_dir) if data_dir is not None else None)
        if given is None:
            raise ValueError("the bench replays ETH/UCY recordings; pass data_dir= or set TWIN_DATA=DIR")
        scenario_mod.check_data_dir(given.resolve())
        self._data_dir, self.split, self.tangible = given.resolve(), split, tangible
        self._windows = windows.split_windows(self._data_dir, split)
        super().__init__(**kwargs)

    def _settings(self) -> tuple[int, float, scenario_mod.Lidar, scenario_mod.Limits, float]:
        # the bench's scenarios keep the defaults
        physics = scenario_mod.Physics()
        dt = scenario_mod.HISTORY_DT_S
        return _DEFAULT_HISTORY, dt, scenario_mod.Lidar(), scenario_mod.Limits(), physics.control_period_s

    def _build(self, seed: int, options: dict[str, Any]) -> episode_mod.Episode:
        from twin.bench import episodes, picks, runner, windows

        unknown = set(options) - {"window", "rep", "bench_seed"}
        if unknown:
            raise ValueError(f"unknown reset options {sorted(unknown)}: window, rep, bench_seed")
        if options and "window" not in options:
            raise ValueError(f"reset options {sorted(options)} choose a pick of a window: give window too")
        if "window" in options:
            i = int(options["window"])
            if not 0 <= i < len(self._windows):
                raise ValueError(f"window {i} is not among the {self.split} split's {len(self._windows)}")
            window = self._windows[i]
            bench_seed, rep = int(options.get("bench_seed", 0)), int(options.get("rep", 0))
            ped = picks.pick(window, bench_seed, rep)
            seed = runner.episode_seed(bench_seed, rep, window)  # the bench row's own lidar noise
        else:
            window = self._windows[int(self.np_random.integers(len(self._windows)))]
            ped = int(window.candidates[int(self.np_random.integers(len(window.candidates)))])
        try:
            built = episodes.build(
                window,
                ped,
                "constant",
                {},
                tangible=self.tangible,
                seed=seed,
                data_dir=self._data_dir,
                scenes=windows.SPLITS[self.split].scenes,
                world_factory=self._worlds,
            )
        except episodes.GoalInObstacle as e:
            raise CannotStart(str(e)) from None
        return built.episode

    def _redraws(self, options: dict[str, Any]) -> bool:
        return "window" not in options


gymnasium.register(id="LoCoBotTwin/Scenario-v0", entry_point="twin.gym:ScenarioEnv")
gymnasium.register(id="LoCoBotTwin/UnivBench-v0", entry_point="twin.gym:UnivBenchEnv")
