"""The only place observations are built: twin state -> `planner.api.Observation`.

People are tracked perfectly (positions from the replay, no detector model) but only within
`tracking_range_m` of the robot, and only while they are in the recording. Their velocity is the one
a tracker has by then (`PeopleReplay.states`): at a dataset sample, the segment arriving there, not the
one leaving it, which would tell a planner where the person turns before they turn. Their history is
sampled at `history_dt_s` back from now, whatever the control period, so a planner trained on
0.4 s data sees 0.4 s data; samples from before a person was seen are zero and invalid (the
paper pads short histories with zeros).

The robot's own history lies on the same instants: the builder records the base position at every
control step (odometry: the twin's exact pose) and samples it at t - k * history_dt_s, exactly at
control instants when the spacing is a whole number of control periods, interpolated between them
otherwise. Before t = 0 the samples come from a `RobotPast` seed (the bench seeds the replaced
person's observed positions); without one they are zero and invalid, never made up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.api import Observation
from twin.lidar import Lidar
from twin.people import PeopleReplay
from twin.robot import DiffDrive
from twin.scenario import HISTORY_STEPS, PERSON_RADIUS_M, Scenario
from twin.staticmap import from_scenario as static_map_of


@dataclass(frozen=True)
class RobotPast:
    """The robot's positions before t = 0: `xy` (N, 2) world, oldest first, at t = -N * dt_s .. -dt_s."""

    xy: np.ndarray
    dt_s: float

    def __post_init__(self) -> None:
        if self.xy.ndim != 2 or self.xy.shape[1] != 2 or not np.isfinite(self.xy).all():
            raise ValueError(f"RobotPast.xy must be finite (N, 2) positions, got shape {self.xy.shape}")
        if not self.dt_s > 0:
            raise ValueError(f"RobotPast.dt_s must be > 0, got {self.dt_s}")


def _whole(ratio: float) -> float:
    """`ratio` rounded where it is a whole number up to rounding error, so that samples land on control steps."""
    return float(round(ratio)) if abs(ratio - round(ratio)) <= 1e-9 * max(1.0, abs(ratio)) else ratio


class ObservationBuilder:
    """Builds one Observation per control step from the robot, the lidar scan and the replay."""

    def __init__(
        self,
        scenario: Scenario,
        robot: DiffDrive,
        lidar: Lidar,
        replay: PeopleReplay | None,
        robot_radius_m: float,
        robot_past: RobotPast | None = None,
    ) -> None:
        self._robot, self._replay = robot, replay
        self._goal = np.array([scenario.goal.x, scenario.goal.y], dtype=float)
        self._range_max = scenario.lidar.range_max_m
        self._range_min = scenario.lidar.range_min_m
        self._scan_angles = lidar.angles_in_base_rad.copy()
        self._scan_origin = lidar.origin_base.copy()
        self._robot_radius = robot_radius_m
        self._static_map = static_map_of(scenario)  # built once; the same object in every Observation
        people = scenario.people
        # without people the schema's defaults: the history's shape must not depend on whether
        # anyone is (or could be) tracked, since planners are built for one shape
        self._track_range = people.tracking_range_m if people is not None else 0.0
        self._person_radius = people.radius_m if people is not None else PERSON_RADIUS_M
        self._history_dt = scenario.history_dt_s
        steps = people.history_steps if people is not None else HISTORY_STEPS
        # offsets of the history instants from now, oldest first, ending at 0
        self._history_offsets = -self._history_dt * np.arange(steps - 1, -1, -1)
        # the robot's track on an axis of control steps: the seed at negative steps, odometry at 0, 1, ...
        self._control_dt = scenario.physics.control_period_s
        self._history_lags = _whole(self._history_dt / self._control_dt) * np.arange(steps - 1, -1, -1)
        if robot_past is None:
            self._past_steps, self._past_xy = np.zeros(0), np.zeros((0, 2))
        else:
            n = len(robot_past.xy)
            self._past_steps = -_whole(robot_past.dt_s / self._control_dt) * np.arange(n, 0, -1)
            self._past_xy = np.asarray(robot_past.xy, dtype=float)
        self._odometry: list[np.ndarray] = []  # (2,) base position at control step i

    def observe(self, t_s: float, scan_ranges_m: np.ndarray) -> Observation:
        pose = self._robot.pose()
        velocity = self._robot.velocity()
        ids, xy, vel, valid = self._tracked(t_s, pose)
        robot_xy, robot_valid = self._robot_history(t_s, pose)
        return Observation(
            t_s=t_s,
            pose_world=pose,
            velocity=velocity,
            goal_world=self._goal,
            scan_ranges_m=scan_ranges_m,
            scan_angles_rad=self._scan_angles,
            scan_origin_robot=self._scan_origin,
            scan_range_min_m=self._range_min,
            scan_range_max_m=self._range_max,
            people_ids=ids,
            people_xy_world=xy,
            people_vel_world=vel,
            people_valid=valid,
            history_dt_s=self._history_dt,
            person_radius_m=self._person_radius,
            robot_radius_m=self._robot_radius,
            static_map=self._static_map,
            robot_xy_history_world=robot_xy,
            robot_history_valid=robot_valid,
        )

    def _robot_history(self, t_s: float, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Record the pose at this control step; the robot's xy (T, 2) and valid (T,) at the history instants."""
        step = int(round(t_s / self._control_dt))
        del self._odometry[step:]  # a rerun episode starts its record again
        if len(self._odometry) != step:
            raise ValueError(f"observe at t = {t_s} s skips control steps {len(self._odometry)}..{step - 1}")
        self._odometry.append(pose[:2].copy())
        known_steps = np.concatenate([self._past_steps, np.arange(step + 1, dtype=float)])
        known_xy = np.concatenate([self._past_xy, np.asarray(self._odometry)])
        at = step - self._history_lags
        valid = at >= known_steps[0]
        xy = np.zeros((len(at), 2))
        xy[valid, 0] = np.interp(at[valid], known_steps, known_xy[:, 0])
        xy[valid, 1] = np.interp(at[valid], known_steps, known_xy[:, 1])
        return xy, valid

    def _tracked(self, t_s: float, pose: np.ndarray) -> tuple[np.ndarray, ...]:
        """People visible now and within range: ids (H,), xy (H, T, 2), vel (H, T, 2), valid (H, T)."""
        n_hist = len(self._history_offsets)
        if self._replay is None or len(self._replay.ids) == 0:
            return (
                np.zeros(0, np.int64),
                np.zeros((0, n_hist, 2)),
                np.zeros((0, n_hist, 2)),
                np.zeros((0, n_hist), bool),
            )
        xy, vel, visible = self._replay.states(t_s + self._history_offsets)  # (T, P, 2), (T, P, 2), (T, P)
        now_xy, now_visible = xy[-1], visible[-1]
        near = np.einsum("pi,pi->p", now_xy - pose[:2], now_xy - pose[:2]) <= self._track_range**2
        tracked = np.flatnonzero(now_visible & near)
        valid = visible[:, tracked].T  # (H, T)
        hist_xy = np.where(valid[..., None], xy[:, tracked].transpose(1, 0, 2), 0.0)
        hist_vel = np.where(valid[..., None], vel[:, tracked].transpose(1, 0, 2), 0.0)
        return self._replay.ids[tracked], hist_xy, hist_vel, valid
