"""People's bodies: the shapes a person is compiled from and the poses `PeopleBodies` gives them.

Two figures, the scenario's `people.body`:

* `CapsuleFigure`: one capsule of `radius_m` and `height_m` on one mocap body, yawed to the motion
  direction (the paper's protocol; the bench runs it).
* `LeggedFigure`: pelvis, torso, head, two legs and two arms, each limb a capsule hinged at its hip or
  shoulder. It is proportioned from `height_m` and walks a procedural gait driven by the replayed
  speed.

Both are kinematic: a person is one mocap body, so people push the robot and are not pushed. The
person's centre (what the tracker reports) is the body's origin, exactly the replayed position. A
limb swings by its geom's pose in the body (`model.geom_pos`/`geom_quat`, which MuJoCo's kinematics
reads at every step), not by a body of its own: mocap bodies cost every physics substep, geoms
nearly nothing (benchmarks/people_bodies.py).

Body frame: x forward (the heading), y to the person's left, z up, origin on the floor below the
centre. A limb hangs along -z from its joint; its swing angle is positive with the lower end forward.

Proportions, as fractions of the body height H: Drillis and Contini (1966), as tabulated in D. A.
Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed., Wiley 2009, Fig. 4.1: shoulder
0.818 H, wrist 0.485 H, hip (greater trochanter) 0.530 H, ankle 0.039 H, shoulder width 0.259 H, hip
width 0.191 H. At the LoCoBot's scan height, 0.637 m, a 1.7 m person is cut at the thighs, 0.26 m
below the hips; the arms end above it (0.78 m).

Gait: the walking ratio, step length over cadence, stays nearly constant across walking speeds for
an adult, about 0.0064 m per step/min (N. Sekiya and H. Nagasaki, "Reproducibility of the walking
patterns of normal young adults: test-retest reliability of the walking ratio (step-length/step-rate)",
Gait & Posture 7(3):225-227, 1998). With v = L * C / 60 this gives step length L = sqrt(60 WR v) and
cadence C = 60 v / L: at 1.3 m/s, 0.71 m and 110 steps/min, the textbook values of free walking. A
stride (two steps) is a full turn of the gait phase, so the phase advances by pi * d / L over a
distance d. The legs swing in antiphase, sin(phase), with the feet L apart at the extremes; the arms
swing opposite to the leg on their side. Below `STILL_SPEED_MPS` a person stands, legs and arms
straight down.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twin.scenario import PERSON_RADIUS_M, Scenario

# Below this speed a person counts as standing still: the replay holds their heading (so that
# annotation jitter of a standing person does not spin their body) and the legged figure stands.
STILL_SPEED_MPS = 0.1

WALKING_RATIO_M_PER_STEP_PER_MIN = 0.0064  # Sekiya and Nagasaki 1998 (module docstring)
MAX_SWING_SIN = 0.6  # a leg swings at most asin(0.6) = 37 deg from vertical: a 1.0 m step for 1.7 m
ARM_SWING_RATIO = 0.6  # an arm's swing angle against its leg's (a choice: it reads as a relaxed walk)
HEADING_LAG_S = 0.25  # the body turns toward the motion direction with this time constant

SKIN_RGBA = (0.93, 0.78, 0.65, 1.0)  # a head's colour, everyone's (a capsule's visual head too)

# Winter 2009, Fig. 4.1 (module docstring), fractions of the height
SHOULDER_Z, WRIST_Z, HIP_Z, ANKLE_Z = 0.818, 0.485, 0.530, 0.039
SHOULDER_WIDTH, HIP_WIDTH = 0.259, 0.191
# capsule radii, fractions of the height (0.068 m thighs, 0.043 m arms, 0.13 m torso for 1.7 m)
LEG_R, ARM_R, TORSO_R, PELVIS_R, HEAD_R = 0.040, 0.025, 0.075, 0.050, 0.065


def step_length_m(speed_mps: np.ndarray) -> np.ndarray:
    """Step length (m) at a walking speed (m/s): sqrt(60 WR v); 0 for a person standing still."""
    v = np.asarray(speed_mps, dtype=np.float64)
    return np.where(v >= STILL_SPEED_MPS, np.sqrt(60.0 * WALKING_RATIO_M_PER_STEP_PER_MIN * np.maximum(v, 0.0)), 0.0)


def cadence_steps_per_min(speed_mps: np.ndarray) -> np.ndarray:
    """Steps per minute at a walking speed (m/s): 60 v / L; 0 standing."""
    v = np.asarray(speed_mps, dtype=np.float64)
    length = step_length_m(v)
    return np.where(length > 0, 60.0 * v / np.where(length > 0, length, 1.0), 0.0)


def yaw_quat(yaw: np.ndarray) -> np.ndarray:
    """(..., 4) w x y z quaternions of rotations by `yaw` (rad) about +z."""
    half = 0.5 * np.asarray(yaw, dtype=np.float64)
    zero = np.zeros_like(half)
    return np.stack([np.cos(half), zero, zero, np.sin(half)], axis=-1)


@dataclass(frozen=True)
class Part:
    """One capsule of a figure (a sphere where `half_m` is 0), in the person's body frame: centred at
    `center` (a limb's: hanging straight down from its `joint`), its axis along the body's z or (the
    pelvis) y axis, `half_m` the half-length of the segment between its caps. `cloth` says how the
    renderer shades it: "shirt", "trousers" or "skin"."""

    name: str
    center: tuple[float, float, float]
    radius_m: float
    half_m: float = 0.0
    axis: str = "z"
    cloth: str = "shirt"
    joint: tuple[float, float, float] | None = None  # a limb's hip or shoulder; None: fixed to the body


@dataclass(frozen=True)
class Pose:
    """People's poses at one instant, P people, J limbs: the bodies' world positions (P, 3) and
    quaternions (P, 4, w x y z); the limbs' geoms in their body's frame, centres (P, J, 3) and
    quaternions (P, J, 4), in the figure's `limbs` order (None for a figure without limbs)."""

    pos: np.ndarray
    quat: np.ndarray
    limb_pos: np.ndarray | None = None
    limb_quat: np.ndarray | None = None


def lowest_z(part: Part) -> float:
    """Height (m) of a part's lowest point with the person upright and still: a limb hangs straight
    down then, and a swing only lifts its lower end."""
    z = part.center[2] - part.radius_m
    return float(z - part.half_m if part.axis == "z" else z)


def _body_pose(xy: np.ndarray, heading: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return np.concatenate([xy, np.zeros((len(xy), 1))], axis=1), yaw_quat(heading)


class CapsuleFigure:
    """One capsule per person (the paper's person: a disc of `radius_m` for the lidar and contacts)."""

    limbs: tuple[int, ...] = ()  # none: within a control interval the body only translates (it turns at the end)

    def __init__(self, radius_m: float, height_m: float) -> None:
        self.radius_m, self.height_m = float(radius_m), float(height_m)
        self.parts = (Part("capsule", (0.0, 0.0, height_m / 2), radius_m, max(height_m / 2 - radius_m, 0.0)),)
        self.reach_m = self.radius_m

    def poses(self, t_s: float, xy: np.ndarray, heading: np.ndarray, visible: np.ndarray) -> Pose:
        """The people's poses at `t_s`: the body at the centre, yawed to the motion direction."""
        return Pose(*_body_pose(xy, heading))


class LeggedFigure:
    """Pelvis, torso, head, two arms and two legs, walking (module docstring).

    Stateful: `poses` must be called in time order (an episode's control steps, a video's frames);
    the gait phase and the smoothed heading integrate what happened since the last call. A person
    who comes on stage starts standing upright, facing the motion, with a phase of their own.
    """

    # parts that swing: leg_l, leg_r, arm_l, arm_r; within a control interval the body turns and the
    # limbs swing (their quaternions are interpolated)
    limbs = (3, 4, 5, 6)

    def __init__(self, radius_m: float, height_m: float) -> None:
        h = float(height_m)
        self.height_m = h
        self.leg_m = (HIP_Z - ANKLE_Z) * h  # hip joint to ankle
        self.arm_m = (SHOULDER_Z - WRIST_Z) * h  # shoulder to wrist
        self.hip_y = HIP_WIDTH / 2 * h - LEG_R * h  # a leg's axis from the midline
        self.shoulder_y = SHOULDER_WIDTH / 2 * h - ARM_R * h
        torso_lo, torso_hi = (HIP_Z + PELVIS_R) * h, (SHOULDER_Z - TORSO_R / 2) * h

        def limb(name: str, y: float, z: float, length: float, r: float, cloth: str) -> Part:
            return Part(name, (0.0, y, z - length / 2), r * h, length / 2, cloth=cloth, joint=(0.0, y, z))

        self.parts = (
            Part("pelvis", (0.0, 0.0, (HIP_Z + PELVIS_R / 2) * h), PELVIS_R * h, self.hip_y, axis="y"),
            Part("torso", (0.0, 0.0, (torso_lo + torso_hi) / 2), TORSO_R * h, (torso_hi - torso_lo) / 2),
            Part("head", (0.0, 0.0, (1.0 - HEAD_R) * h), HEAD_R * h, cloth="skin"),
            limb("leg_l", self.hip_y, HIP_Z * h, self.leg_m, LEG_R, "trousers"),
            limb("leg_r", -self.hip_y, HIP_Z * h, self.leg_m, LEG_R, "trousers"),
            limb("arm_l", self.shoulder_y, SHOULDER_Z * h, self.arm_m, ARM_R, "shirt"),
            limb("arm_r", -self.shoulder_y, SHOULDER_Z * h, self.arm_m, ARM_R, "shirt"),
        )
        self._joints = np.array([self.parts[k].joint for k in self.limbs])  # (J, 3)
        self._half = np.array([self.parts[k].half_m for k in self.limbs])  # (J,)
        arm_swing = math.asin(MAX_SWING_SIN) * ARM_SWING_RATIO
        # nothing of the body is farther from the centre than this, horizontally (contact prefilter)
        self.reach_m = max(
            TORSO_R * h,
            self.hip_y + PELVIS_R * h,
            math.hypot(self.hip_y, self.leg_m * MAX_SWING_SIN) + LEG_R * h,
            math.hypot(self.shoulder_y, self.arm_m * math.sin(arm_swing)) + ARM_R * h,
        )
        self._t: float | None = None
        self._xy = self._phase = self._heading = self._seen = None
        self._cache: Pose | None = None

    def swing_rad(self, speed_mps: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """The left leg's swing angle (rad) at a speed and gait phase; the right leg's is its negative."""
        sin_max = np.minimum(step_length_m(speed_mps) / (2.0 * self.leg_m), MAX_SWING_SIN)
        return np.arcsin(sin_max) * np.sin(phase)

    def poses(self, t_s: float, xy: np.ndarray, heading: np.ndarray, visible: np.ndarray) -> Pose:
        """The people's poses at `t_s` (calls in time order; the same instant again is the same pose)."""
        if self._t is not None and t_s == self._t and self._cache is not None:
            return self._cache
        p = len(xy)
        if self._t is None or t_s < self._t or self._xy.shape != xy.shape:
            # phases spread by the golden angle, so a crowd does not step in unison
            self._phase = np.arange(p) * (2 * math.pi * (math.sqrt(5.0) - 1.0) / 2.0)
            self._heading = np.array(heading, dtype=np.float64)
            self._seen = np.zeros(p, bool)
            self._xy, dt = np.array(xy, dtype=np.float64), 0.0
        else:
            dt = t_s - self._t
        keep = self._seen & visible
        walked = np.where(keep, np.linalg.norm(xy - self._xy, axis=1), 0.0)
        speed = walked / dt if dt > 0 else np.zeros(p)
        length = step_length_m(speed)
        self._phase = self._phase + np.where(length > 0, math.pi * walked / np.where(length > 0, length, 1.0), 0.0)
        turn = np.angle(np.exp(1j * (heading - self._heading)))
        self._heading = np.where(keep, self._heading + turn * (1.0 - math.exp(-dt / HEADING_LAG_S)), heading)
        self._seen, self._xy, self._t = visible.copy(), np.array(xy, dtype=np.float64), t_s

        leg = self.swing_rad(speed, self._phase)
        swing = np.stack([leg, -leg, -ARM_SWING_RATIO * leg, ARM_SWING_RATIO * leg], axis=1)  # (P, J)
        # a turn about the body's y axis by -swing puts the lower end forward: (0, 0, -a) goes to
        # (a sin(swing), 0, -a cos(swing)); its quaternion is (cos(-swing/2), 0, sin(-swing/2), 0)
        limb_pos = self._joints + self._half[:, None] * np.stack(
            [np.sin(swing), np.zeros_like(swing), -np.cos(swing)], axis=-1
        )
        zero = np.zeros_like(swing)
        limb_quat = np.stack([np.cos(swing / 2), zero, -np.sin(swing / 2), zero], axis=-1)
        self._cache = Pose(*_body_pose(xy, self._heading), limb_pos, limb_quat)
        return self._cache


Figure = CapsuleFigure | LeggedFigure


def figure_of(scenario: Scenario) -> Figure:
    """A new figure of the scenario's people (`people.body`); the defaults' capsule without people."""
    p = scenario.people
    if p is None:
        return CapsuleFigure(PERSON_RADIUS_M, 1.7)
    return LeggedFigure(p.radius_m, p.height_m) if p.body == "legged" else CapsuleFigure(p.radius_m, p.height_m)
