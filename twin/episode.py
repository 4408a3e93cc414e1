"""One episode, end to end: the control step of ARCHITECTURE.md.

    t = 0: people placed, kinematics, scan, observe, metrics, plan, command, step observers
    every control period:
      physics substeps with the current command (people moved at every substep, as recorded)
      kinematics refreshed -> lidar scan (at its own rate) -> observe -> metrics -> plan
      -> robot.apply -> step observers
The loop is a `Run` (`Episode.start`), one command a control step: `Episode.run` asks the scenario's
planner for each, `twin.gym` an agent.
The planner sees only the Observation; the robot is the only writer of controls; the lidar is the
only ray caster. Step observers (recording, rendering) get read-only access after each step.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

import mujoco
import numpy as np

import planner.api as papi
from twin import body, names, planners, scenes
from twin import people as people_mod
from twin import scenario as scenario_mod
from twin import world as world_mod
from twin.lidar import Lidar
from twin.metrics import EpisodeMetrics
from twin.observe import ObservationBuilder, RobotPast
from twin.robot import DiffDrive, robot_radius_m
from twin.scenario import Scenario

_NO_PEOPLE = (np.zeros((0, 2)), np.zeros(0), np.zeros(0, bool))
REACH_MARGIN_M = 0.5
WARNING_NAMES = [mujoco.mjtWarning(i).name for i in range(int(mujoco.mjtWarning.mjNWARNING))]


@dataclass(frozen=True)
class Failure:
    """Why an episode could not go on: what happened, when, and what to change."""

    kind: str  # a MuJoCo warning name (mjWARN_BADQACC, ...) or one of the twin's own checks
    t_s: float
    step: int
    message: str
    fix: str

    def as_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)

    def __str__(self) -> str:
        return f"{self.kind} at t = {self.t_s:.3f} s (control step {self.step}): {self.message}; {self.fix}"


class PhysicsError(RuntimeError):
    """The simulation cannot go on (diverged, overflowed, or started in an impossible state).

    The episode stops with status physics_error instead of MuJoCo silently resetting it.
    """

    def __init__(self, failure: Failure) -> None:
        self.failure = failure
        super().__init__(str(failure))


@dataclass(frozen=True)
class StepView:
    """What step observers see after each control step (read-only by convention)."""

    step: int
    t_s: float
    observation: papi.Observation
    command: papi.Command
    info: papi.PlanInfo
    world: world_mod.World
    people_ids: np.ndarray  # (P,) dataset ids of all replayed people (stable for the episode)
    people_xy: np.ndarray  # (P, 2) world positions now (meaningless where not visible)
    people_heading_rad: np.ndarray  # (P,)
    people_visible: np.ndarray  # (P,) on stage now


class StepObserver(Protocol):
    def __call__(self, view: StepView) -> None: ...


@dataclass
class EpisodeResult:
    metrics: dict[str, object]
    final_state: np.ndarray  # mj_getState(mjSTATE_INTEGRATION): the exact physics state at the end
    plan_ms: list[float] = field(default_factory=list)  # wall-clock per plan call (not a result)


@dataclass
class Episode:
    """A built episode: world, replay, robot, lidar, observation builder, planner and metrics, ready to run."""

    scenario: Scenario
    world: world_mod.World
    replay: people_mod.PeopleReplay | None
    bodies: people_mod.PeopleBodies | None
    robot: DiffDrive
    lidar: Lidar
    observations: ObservationBuilder
    planner: papi.Planner
    metrics: EpisodeMetrics

    @classmethod
    def build(
        cls,
        scenario: Scenario,
        scenario_path: Path,
        data_dir: Path | None,
        tracks: people_mod.TrackSet | None = None,
        world_factory: Callable[[Scenario, int], world_mod.World] = world_mod.build,
        robot_past: RobotPast | None = None,
    ) -> Episode:
        """Read the people file, compile the world, and construct every component (errors before any step).

        For the bench, which builds many episodes from one file: `tracks`, the people file already read;
        `world_factory(scenario, people_count)`, a world ready at its start state (default: compile one);
        `robot_past`, the robot's positions before t = 0 in its observed history (a takeover's seed)."""
        scenario = scenes.resolve(scenario, scenario_path, data_dir)
        replay = people_mod.replay_of(scenario, scenario_path, data_dir, tracks)
        world = world_factory(scenario, 0 if replay is None else len(replay.ids))
        model, data = world.model, world.data
        bodies = None
        if replay is not None:
            # a figure of this episode's own: a legged figure's gait integrates the episode (a world is reused)
            bodies = people_mod.PeopleBodies(
                model, data, world.person_mocap, world.person_geoms, body.figure_of(scenario)
            )
        # one seed per episode: independent streams for the lidar noise and the planner
        lidar_seq, planner_seq = np.random.SeedSequence(scenario.seed).spawn(2)
        lidar = Lidar(model, data, world.lidar_site, world.base_body, scenario.lidar, np.random.default_rng(lidar_seq))
        limits = scenario.robot.limits.robot_limits()
        robot = DiffDrive(model, data, limits, scenario.physics.control_period_s, prefix=names.ROBOT_PREFIX)
        robot_radius = robot_radius_m(model, world.base_body, world.robot_geoms)
        observations = ObservationBuilder(scenario, robot, lidar, replay, robot_radius, robot_past)
        planner = planners.make(scenario)
        planner.reset(int(planner_seq.generate_state(1, dtype=np.uint64)[0]))
        metrics = EpisodeMetrics(
            goal_xy=np.array([scenario.goal.x, scenario.goal.y]),
            goal_tolerance_m=scenario.goal.tolerance_m,
            timeout_s=scenario.timeout_s,
            robot_radius_m=robot_radius,
            person_reach_m=world.figure.reach_m,
            model=model,
            robot_geoms=world.robot_geoms,
            person_geoms=world.person_geoms,
            obstacle_geoms=world.obstacle_geoms,
        )
        return cls(scenario, world, replay, bodies, robot, lidar, observations, planner, metrics)

    @property
    def people_ids(self) -> np.ndarray:
        """(P,) dataset ids of the replayed people, in body order."""
        return self.replay.ids if self.replay is not None else np.zeros(0, np.int64)

    def run(
        self, progress: Callable[[float], None] | None = None, step_observers: tuple[StepObserver, ...] = ()
    ) -> EpisodeResult:
        """Run to the goal, the timeout or a physics error with the scenario's planner; returns metrics
        and the final state."""
        run = self.start(progress, step_observers)
        plan_ms: list[float] = []
        while run.observation is not None:
            t0 = time.perf_counter()
            cmd, info = self.planner.plan(run.observation)
            plan_ms.append((time.perf_counter() - t0) * 1e3)
            run.act(cmd, info)
        return run.result(plan_ms)

    def start(
        self, progress: Callable[[float], None] | None = None, step_observers: tuple[StepObserver, ...] = ()
    ) -> Run:
        """The episode at t = 0, waiting for its first command (`Run`): for a controller other than the
        scenario's planner (a Gymnasium agent). An episode is started once."""
        return Run(self, progress, step_observers)

    def _apply(self, cmd: papi.Command, t_s: float, step: int) -> papi.Command:
        if not (np.isfinite(cmd.v_mps) and np.isfinite(cmd.w_radps)):
            # MuJoCo would zero every control on a NaN; the twin stops and says who sent it
            raise PhysicsError(
                Failure(
                    "non_finite_command",
                    t_s,
                    step,
                    f"planner {self.scenario.planner.name!r} returned v = {cmd.v_mps}, w = {cmd.w_radps}",
                    "fix the planner (or its parameters); commands must be finite",
                )
            )
        return self.robot.apply(cmd)

    def _check_start(self, now: people_mod.PeopleState | None) -> None:
        """Refuse start states the physics cannot resolve sensibly (checked after the first mj_forward)."""
        model, data = self.world.model, self.world.data
        timeconst = _min_contact_timeconst(model, self.world.robot_geoms)
        if model.opt.timestep > timeconst / 2:
            raise PhysicsError(
                Failure(
                    "timestep_too_large",
                    0.0,
                    0,
                    f"physics.timestep_s = {model.opt.timestep:g} s is above half the robot's contact time constant "
                    f"({timeconst:g} s), where MuJoCo silently makes contacts softer than the model says",
                    f"use physics.timestep_s <= {timeconst / 2:g} (default 0.002)",
                )
            )
        pose = self.robot.pose()
        # intangible people pass through the robot: a start among them is a collision the metrics count
        if now is not None and now.visible.any() and self.scenario.people.tangible:
            inside = self.metrics.touching(pose[:2], now.xy, now.visible, data)
            if inside.any():
                ids = self.people_ids[inside].tolist()
                raise PhysicsError(
                    Failure(
                        "person_inside_robot",
                        0.0,
                        0,
                        f"people {ids} start overlapping the robot at ({pose[0]:.2f}, {pose[1]:.2f})",
                        "move robot.start, or add those ids to people.exclude_ids",
                    )
                )
        g = data.contact.geom[: data.ncon]
        robot = np.isin(g, self.world.robot_geoms)
        obstacle = np.isin(g, self.world.obstacle_geoms)
        deep = data.contact.dist[: data.ncon] < -1e-3
        stuck = ((robot[:, 0] & obstacle[:, 1]) | (robot[:, 1] & obstacle[:, 0])) & deep
        if stuck.any():
            raise PhysicsError(
                Failure(
                    "robot_inside_obstacle",
                    0.0,
                    0,
                    f"the robot starts inside an obstacle at ({pose[0]:.2f}, {pose[1]:.2f})",
                    "move robot.start or the obstacle",
                )
            )


class Run:
    """An episode in progress, one control step per command.

    At each control step the run scans, observes and updates the metrics on arriving; `observation` is
    what a controller sees then, and `ending` the metrics' termination when this step is the last
    (the goal, the timeout, tipped over). `act(cmd, info)` applies the command and shows the step to
    the observers; unless the step was the last, it runs the physics to the next one. After the last
    step's command, or a physics error (recorded in the metrics as in any episode), `observation` is
    None and `done` the termination. `Episode.run` drives it with the scenario's planner; `twin.gym`
    with an agent's actions.
    """

    def __init__(
        self, episode: Episode, progress: Callable[[float], None] | None, step_observers: tuple[StepObserver, ...]
    ) -> None:
        self.episode, self._progress, self._observers = episode, progress, step_observers
        sc = episode.scenario
        self._substeps = sc.physics.substeps
        self._n_steps = int(round(sc.timeout_s / sc.physics.control_period_s))
        # tangible people are placed after every substep; intangible ones touch nothing between control
        # steps, where rays and metrics look at them, so they are placed only at the interval's end
        self._first_placed = 0 if sc.people is not None and sc.people.tangible else self._substeps - 1
        self._fracs = np.arange(self._first_placed + 1, self._substeps + 1) / self._substeps
        # whose limbs may touch the robot within a control interval: the robot's footprint, a person's
        # reach, and a margin for the robot's own travel (0.07 m at 0.7 m/s) and a push
        self._reach_m = episode.metrics.robot_radius_m + episode.world.figure.reach_m + REACH_MARGIN_M
        self._warnings_seen = np.zeros(len(WARNING_NAMES), dtype=np.int64)
        self._scan: np.ndarray | None = None
        self.step, self.t_s = 0, 0.0
        self.observation: papi.Observation | None = None
        self.ending: str | None = None  # the termination, when the current step is the episode's last
        self.done: str | None = None  # the metrics' termination once the episode has ended
        self._now = episode.replay.state(0.0) if episode.replay is not None else None
        episode.robot.reset(sc.robot.start.v_mps, sc.robot.start.w_radps)

        def begin() -> None:
            if self._now is not None:
                episode.bodies.apply(self._now)
            mujoco.mj_forward(episode.world.model, episode.world.data)
            episode._check_start(self._now)
            self._arrive()

        self._guarded(begin)

    def _arrive(self) -> None:
        """Scan (at the lidar's rate), observe and account for the current control step."""
        ep = self.episode
        if self.step % ep.scenario.lidar_every == 0:
            self._scan = ep.lidar.scan()
        obs = self.observation = ep.observations.observe(self.t_s, self._scan)
        people_xy, _, visible = self._people()
        self.ending = ep.metrics.update(
            self.t_s, obs.pose_world[:2], ep.robot.tilt_rad(), people_xy, visible, ep.world.data
        )

    def _people(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The replayed people now: positions (P, 2), headings (P,), who is on stage (P,)."""
        now = self._now
        return (now.xy, now.heading_rad, now.visible) if now is not None else _NO_PEOPLE

    def act(self, cmd: papi.Command, info: papi.PlanInfo | None = None) -> None:
        """Apply `cmd` at this control step and go on to the next (see the class)."""
        if self.observation is None:
            raise RuntimeError("the episode has ended; start another")
        self._guarded(lambda: self._act(cmd, info if info is not None else papi.PlanInfo()))

    def view(self, command: papi.Command, info: papi.PlanInfo) -> StepView:
        """The current control step as observers see it, with this command and plan."""
        if self.observation is None:
            raise RuntimeError("the episode has ended")
        ep = self.episode
        people_xy, heading, visible = self._people()
        return StepView(
            self.step, self.t_s, self.observation, command, info, ep.world, ep.people_ids, people_xy, heading, visible
        )

    def _act(self, cmd: papi.Command, info: papi.PlanInfo) -> None:
        ep, obs, now = self.episode, self.observation, self._now
        model, data = ep.world.model, ep.world.data
        applied = ep._apply(cmd, self.t_s, self.step)
        view = self.view(applied, info)
        for observer in self._observers:
            observer(view)
        if self._progress is not None:
            self._progress(self.t_s)
        if self.ending is not None or self.step >= self._n_steps:
            self._finish()
            return
        self.step += 1
        t_next = self.step * ep.scenario.physics.control_period_s
        if now is not None:
            following = ep.replay.state(t_next)
            near = (
                ep.bodies.near(now, following, obs.pose_world[:2], self._reach_m) if self._first_placed == 0 else None
            )
            ep.bodies.begin_interval(now, following, self._fracs, near)
        for k in range(self._substeps):
            mujoco.mj_step(model, data)
            if now is not None and k >= self._first_placed:
                ep.bodies.place(k - self._first_placed)
        if now is not None:
            self._now = following
        self.t_s = t_next
        # people were moved after the last mj_step; refresh the kinematics so that rays,
        # observation and metrics all see the same instant (mj_step recomputes it anyway)
        mujoco.mj_kinematics(model, data)
        _check_physics(data, self._warnings_seen, self.t_s, self.step, ep.scenario.physics.memory_mb)
        self._arrive()

    def _finish(self) -> None:
        self.observation = None
        self.done = str(self.episode.metrics.termination)

    def _guarded(self, action: Callable[[], None]) -> None:
        sc = self.episode.scenario
        try:
            action()
        except PhysicsError as e:
            self.episode.metrics.fail(self.t_s, "physics_error", e.failure.as_dict())
            self._finish()
        except mujoco.FatalError as e:
            # MuJoCo's arena can also run out before any contact is counted (the collision pass's
            # scratch space grows with the geoms in a crowd): the same shortage, the same fix
            if "out of memory" not in str(e):
                raise
            failure = Failure(
                "out_of_memory",
                self.t_s,
                self.step,
                f"MuJoCo ran out of memory: {str(e).splitlines()[0]}",
                scenario_mod.memory_fix(sc.physics.memory_mb),
            )
            self.episode.metrics.fail(self.t_s, "physics_error", failure.as_dict())
            self._finish()

    def result(self, plan_ms: list[float] | None = None) -> EpisodeResult:
        """The metrics and the exact physics state now (at the end, once `observation` is None)."""
        model, data = self.episode.world.model, self.episode.world.data
        final = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_INTEGRATION))
        mujoco.mj_getState(model, data, final, mujoco.mjtState.mjSTATE_INTEGRATION)
        return EpisodeResult(self.episode.metrics.summary(), final, list(plan_ms or []))


def _min_contact_timeconst(model: mujoco.MjModel, geoms: np.ndarray) -> float:
    """Smallest contact time constant (solref[0], s) among the geoms (positive = time-constant form)."""
    timeconst = model.geom_solref[geoms, 0]
    timeconst = timeconst[timeconst > 0]
    return float(timeconst.min()) if timeconst.size else float(model.opt.o_solref[0])


def _check_physics(data: mujoco.MjData, seen: np.ndarray, t_s: float, step: int, memory_mb: int) -> None:
    counts = np.array([data.warning[i].number for i in range(len(seen))], dtype=np.int64)
    new = np.flatnonzero(counts > seen)
    seen[:] = counts
    finite = np.isfinite(data.qpos).all() and np.isfinite(data.qvel).all()
    if not len(new) and finite:
        return
    kinds = [WARNING_NAMES[i] for i in new] or ["non_finite_state"]
    if {"mjWARN_CONTACTFULL", "mjWARN_CNSTRFULL"} & set(kinds):
        raise PhysicsError(
            Failure(
                kinds[0],
                t_s,
                step,
                f"MuJoCo ran out of memory for contacts and constraints ({data.ncon} contacts)",
                scenario_mod.memory_fix(memory_mb),
            )
        )
    raise PhysicsError(
        Failure(
            ", ".join(kinds),
            t_s,
            step,
            "the simulation diverged (MuJoCo's automatic reset is disabled)",
            "check the commands and the people placement, or lower physics.timestep_s",
        )
    )


def run(
    scenario: Scenario,
    scenario_path: Path,
    data_dir: Path | None,
    progress: Callable[[float], None] | None = None,
    step_observers: tuple[StepObserver, ...] = (),
) -> EpisodeResult:
    """Build and run one episode."""
    return Episode.build(scenario, scenario_path, data_dir).run(progress, step_observers)
