"""Episode metrics: collisions, contacts, distances, progress and the termination reason.

Two kinds of collision are reported, because they answer different questions:
- the paper's centre-distance collisions (Moder, Adhisaputra, Pauli, "Navigating the Human Maze",
  Results: coll<0.21 m and coll<0.31 m), `collision_021` / `collision_031`: the robot's centre
  came within 0.21 m / 0.31 m of a person's centre (comparable with the literature when people are
  intangible: tangible capsules in contact stay 0.36-0.42 m apart, by direction, legged bodies
  about 0.25 m or more);
- physical contact, `person_contact`: a robot collision geom touches a person's body, by the
  exact geometry (`mj_geomDistance` <= 0, whether or not people are tangible) or a MuJoCo contact.
  The robot's footprint radius (the farthest reach of its collision geoms, 0.227 m for the
  LoCoBot with the arm box in front) only preselects the people close enough to check: a centre
  distance test with it would report contact for a person 0.39 m beside the base, 0.01 m clear
  of the 0.178 m chassis.

`success` is the twin's: goal reached with no person contact and no centre-distance collision.
`success_paper` is the paper's: goal reached with no centre distance below 0.21 m.
Only visible (on-stage) people count. Checked at every control step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import mujoco
import numpy as np

PAPER_COLLISION_M = (0.21, 0.31)
# 45 degrees: on a flat floor the wheels and casters keep the base within a degree or two, so a
# tilt this large means people knocked it over; the episode ends there as a failure.
TIPPED_OVER_RAD = 0.785


@dataclass
class EpisodeMetrics:
    """Running state of one episode's metrics; `summary()` is what metrics.json holds."""

    goal_xy: np.ndarray
    goal_tolerance_m: float
    timeout_s: float
    robot_radius_m: float
    person_reach_m: float  # no part of a person is farther from their centre, horizontally
    model: mujoco.MjModel
    robot_geoms: np.ndarray
    person_geoms: np.ndarray  # (P, G) each person's collision geoms
    obstacle_geoms: np.ndarray
    steps: int = 0
    t_s: float = 0.0
    path_length_m: float = 0.0
    min_person_distance_m: float = math.inf
    first_collision_021_s: float | None = None
    first_collision_031_s: float | None = None
    first_person_contact_s: float | None = None
    first_obstacle_contact_s: float | None = None
    time_to_goal_s: float | None = None
    termination: str | None = None
    error: dict[str, object] | None = None
    _last_xy: np.ndarray | None = None
    _robot_mask: np.ndarray = field(init=False, repr=False)
    _person_mask: np.ndarray = field(init=False, repr=False)
    _obstacle_mask: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # geom id -> kind lookups, so a step's contacts are classified without a Python loop
        ngeom = self.model.ngeom
        self._robot_mask = np.zeros(ngeom, bool)
        self._robot_mask[self.robot_geoms] = True
        self._person_mask = np.zeros(ngeom, bool)
        self._person_mask[np.asarray(self.person_geoms).reshape(-1)] = True
        self._obstacle_mask = np.zeros(ngeom, bool)
        self._obstacle_mask[self.obstacle_geoms] = True
        collides = (self.model.geom_contype[self.robot_geoms] != 0) | (
            self.model.geom_conaffinity[self.robot_geoms] != 0
        )
        self._robot_collision = [int(g) for g in self.robot_geoms[collides]]

    def update(
        self,
        t_s: float,
        robot_xy: np.ndarray,
        robot_tilt_rad: float,
        people_xy: np.ndarray,
        people_visible: np.ndarray,
        data: mujoco.MjData,
    ) -> str | None:
        """Account for one control step; returns the termination reason once the episode is over.

        robot_xy (2,) base centre, robot_tilt_rad its tilt from upright; people_xy (P, 2) world
        positions, people_visible (P,) bool.
        """
        self.steps += 1
        self.t_s = t_s
        if self._last_xy is not None:
            self.path_length_m += float(np.linalg.norm(robot_xy - self._last_xy))
        self._last_xy = robot_xy.copy()
        if people_visible.any():
            d = float(np.min(np.linalg.norm(people_xy[people_visible] - robot_xy, axis=1)))
            self.min_person_distance_m = min(self.min_person_distance_m, d)
            if d < PAPER_COLLISION_M[0] and self.first_collision_021_s is None:
                self.first_collision_021_s = t_s
            if d < PAPER_COLLISION_M[1] and self.first_collision_031_s is None:
                self.first_collision_031_s = t_s
            if self.first_person_contact_s is None and self.touching(robot_xy, people_xy, people_visible, data).any():
                self.first_person_contact_s = t_s
        self._contacts(t_s, data)
        if robot_tilt_rad > TIPPED_OVER_RAD:
            self.termination = "tipped_over"
            self.error = {
                "kind": "tipped_over",
                "t_s": t_s,
                "step": self.steps - 1,
                "message": f"the robot tipped over (tilt {math.degrees(robot_tilt_rad):.0f} deg)",
                "fix": "people pushed it over: give them a wider berth in the planner",
            }
        elif np.linalg.norm(robot_xy - self.goal_xy) <= self.goal_tolerance_m:
            self.time_to_goal_s = t_s
            self.termination = "goal"
        elif t_s >= self.timeout_s - 1e-9:
            self.termination = "timeout"
        return self.termination

    def touching(
        self, robot_xy: np.ndarray, people_xy: np.ndarray, visible: np.ndarray, data: mujoco.MjData
    ) -> np.ndarray:
        """(P,) bool: which visible people's bodies a robot collision geom touches now (exact geometry)."""
        reach = self.robot_radius_m + self.person_reach_m  # nobody farther can touch
        out = np.zeros(len(people_xy), bool)
        for i in np.flatnonzero(visible & (np.linalg.norm(people_xy - robot_xy, axis=1) < reach)):
            out[i] = any(
                mujoco.mj_geomDistance(self.model, data, g, int(part), 0.01, None) <= 0.0
                for part in self.person_geoms[i]
                for g in self._robot_collision
            )
        return out

    def _contacts(self, t_s: float, data: mujoco.MjData) -> None:
        if data.ncon == 0:
            return
        g = data.contact.geom[: data.ncon]
        robot = self._robot_mask[g]
        pair = robot[:, 0] ^ robot[:, 1]
        other = np.where(robot[:, 0], g[:, 1], g[:, 0])[pair]
        if self.first_person_contact_s is None and self._person_mask[other].any():
            self.first_person_contact_s = t_s
        if self.first_obstacle_contact_s is None and self._obstacle_mask[other].any():
            self.first_obstacle_contact_s = t_s

    def fail(self, t_s: float, reason: str, error: dict[str, object]) -> None:
        self.t_s, self.termination, self.error = t_s, reason, error

    def summary(self) -> dict[str, object]:
        reached = self.termination == "goal"
        coll021 = self.first_collision_021_s is not None
        contact = self.first_person_contact_s is not None
        return {
            "termination": self.termination,
            "success": reached and not contact and not coll021,
            "success_paper": reached and not coll021,
            "reached_goal": reached,
            "timeout": self.termination == "timeout",
            "collision_021": coll021,
            "collision_031": self.first_collision_031_s is not None,
            "person_contact": contact,
            "obstacle_contact": self.first_obstacle_contact_s is not None,
            "first_collision_021_s": self.first_collision_021_s,
            "first_collision_031_s": self.first_collision_031_s,
            "first_person_contact_s": self.first_person_contact_s,
            "first_obstacle_contact_s": self.first_obstacle_contact_s,
            "time_to_goal_s": self.time_to_goal_s,
            "path_length_m": self.path_length_m,
            "min_person_distance_m": None if math.isinf(self.min_person_distance_m) else self.min_person_distance_m,
            "final_goal_distance_m": None
            if self._last_xy is None
            else float(np.linalg.norm(self._last_xy - self.goal_xy)),
            "sim_time_s": self.t_s,
            "steps": self.steps,
            "error": self.error,
        }


def reported(summary: dict[str, object], control_period_s: float) -> dict[str, object]:
    """`summary` as metrics.json holds it: every time (a whole number of control periods) rounded to the
    period's decimals, so 71 steps of 0.1 s read 7.1 and not 71 * 0.1 = 7.1000000000000005."""
    digits = next((d for d in range(10) if abs(round(control_period_s, d) - control_period_s) < 1e-12), 10)

    def tidy(key: str, value: object) -> object:
        if isinstance(value, dict):
            return {k: tidy(k, v) for k, v in value.items()}
        if key.endswith("_s") and isinstance(value, float):
            return round(value, digits)
        return value

    return {k: tidy(k, v) for k, v in summary.items()}
