"""Replayed pedestrians: interpolate ETH/UCY tracks in time, drive mocap bodies.

Two small pieces, one per concern, on top of the track reader `planner.tracks` (re-exported here:
`read_tracks`, `TrackSet`, `DatasetError`):

* `PeopleReplay` maps episode time to people's world positions, velocities, headings and
  visibility, vectorised over all people (and over many instants for history queries).
* `PeopleBodies` writes a `PeopleState` into `data.mocap_pos` / `data.mocap_quat`, parking people
  who are not visible far off stage, out of reach of the lidar and of contacts.

Time base (see `planner.tracks`). A sample's dataset time is
`tau = (frame - first_frame) / frame_step * seconds_per_step`, with `first_frame` the smallest frame
id in the file. Episode time `t` maps to `tau = start_s + t`. `seconds_per_step` is a replay
parameter; a scenario's default is the file's own, `planner.tracks.seconds_per_step`.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from planner.tracks import (
    SUPERPOSE_ID_STRIDE,
    DatasetError,
    Track,
    TrackFormat,
    TrackSet,
    read_recording,
    read_tracks,
    superpose,
)
from twin import names
from twin import scenario as scenario_mod
from twin.body import STILL_SPEED_MPS, Figure
from twin.scenario import Scenario

if TYPE_CHECKING:  # the replay must work without importing MuJoCo
    import mujoco

__all__ = [
    "DatasetError",
    "Track",
    "TrackFormat",
    "TrackSet",
    "read_tracks",
    "read_recording",
    "superpose",
    "SUPERPOSE_ID_STRIDE",
    "PeopleState",
    "PeopleReplay",
    "PeopleBodies",
    "offstage_xy",
]

# Replay positions are compared in units of frame steps; an instant within this many steps of a
# sample counts as that sample. It absorbs the rounding of `start_s + t` and of `tau / dt`
# (e.g. 3.2 + 0.4 = 3.6000000000000005 s), which would otherwise make a person blink out at the
# exact instant of their last sample. 1e-9 steps is 0.4 ns at 0.4 s per step.
_SNAP_STEPS = 1e-9

# Where people who are not visible are parked, and where the world compiles their bodies: person i at
# (OFFSTAGE_X0_M + OFFSTAGE_PITCH_M * i, OFFSTAGE_Y_M). 10 km is far beyond the lidar's 12 m range and
# any scene; 3 m apart, so parked capsules (radius about 0.2 m) never touch each other either.
OFFSTAGE_X0_M = 1.0e4
OFFSTAGE_Y_M = 1.0e4
OFFSTAGE_PITCH_M = 3.0


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class PeopleState:
    """People at one instant, in the world frame. P = number of people in the replay.

    t_s: episode time (s). xy: (P, 2) position (m). vel: (P, 2) velocity (m/s), zero when not
    visible. heading_rad: (P,) direction of motion, counter-clockwise from +x; held while standing
    still. visible: (P,) bool. For people who are not visible, xy is the track clamped to its span
    (or interpolated across a gap) and must not be treated as an observation.
    """

    t_s: float
    xy: np.ndarray
    vel: np.ndarray
    heading_rad: np.ndarray
    visible: np.ndarray


class PeopleReplay:
    """Replay of a window of a `TrackSet` in episode time, vectorised over people and instants.

    Positions are linear interpolations between consecutive samples (exact at sample instants);
    velocity is the derivative of that interpolation. At a sample instant, where the path turns,
    `state` (what the bodies are driven by) takes the segment leaving the sample (the arriving one at
    a track's last sample or before a gap), while `states` (what the observation is built from)
    takes the arriving one: the velocity a tracker can have measured by then. The leaving segment
    is the next 0.4 s of the recording; handing it to a planner would show it where the person is
    going before they turn. A person is visible for
    tau within their track's time span and not inside a gap (two consecutive samples more than
    one frame step apart).

    Arguments: seconds_per_step (s per frame step; the file's own is
    `planner.tracks.seconds_per_step`), start_s (dataset time of episode time 0, s), duration_s (length of the window,
    s; only people visible somewhere in [start_s, start_s + duration_s] are kept, ordered by ped
    id), offset_xy (m) and offset_yaw_rad: world = R(offset_yaw) @ dataset_xy + offset_xy.
    hide_after_s: ped id -> episode time (s) after which that person is removed (not visible), as
    the benchmark does with the person the robot replaces.
    """

    def __init__(
        self,
        tracks: TrackSet,
        *,
        seconds_per_step: float,
        start_s: float,
        duration_s: float,
        offset_xy: tuple[float, float] = (0.0, 0.0),
        offset_yaw_rad: float = 0.0,
        hide_after_s: Mapping[int, float] | None = None,
    ) -> None:
        for name, value in (
            ("seconds_per_step", seconds_per_step),
            ("start_s", start_s),
            ("duration_s", duration_s),
            ("offset_yaw_rad", offset_yaw_rad),
        ):
            if not math.isfinite(value):
                raise ValueError(f"PeopleReplay: {name} must be finite, got {value!r}")
        if seconds_per_step <= 0:
            raise ValueError(f"PeopleReplay: seconds_per_step must be > 0, got {seconds_per_step!r}")
        if duration_s < 0:
            raise ValueError(f"PeopleReplay: duration_s must be >= 0, got {duration_s!r}")
        offset = np.asarray(offset_xy, dtype=np.float64)
        if offset.shape != (2,) or not np.all(np.isfinite(offset)):
            raise ValueError(f"PeopleReplay: offset_xy must be 2 finite numbers, got {offset_xy!r}")

        self.tracks = tracks
        self.seconds_per_step = float(seconds_per_step)
        self.start_s = float(start_s)
        self.duration_s = float(duration_s)
        step = tracks.frame_step

        # Window in units of frame steps since first_frame.
        win_lo = self.start_s / self.seconds_per_step
        win_hi = (self.start_s + self.duration_s) / self.seconds_per_step
        kept: list[tuple[Track, float, np.ndarray, np.ndarray]] = []
        for tr in tracks.tracks:  # construction only: tracks are kept in ped-id order
            slot0 = (tr.frames[0] - tracks.first_frame) / step  # first sample, in steps
            slots = (tr.frames - tr.frames[0]) // step  # exact: validated multiples
            s = slots + slot0
            seg_ok = np.diff(slots) == 1
            sample_in = np.any((s >= win_lo - _SNAP_STEPS) & (s <= win_hi + _SNAP_STEPS))
            seg_in = np.any(seg_ok & (s[:-1] <= win_hi) & (s[1:] >= win_lo))
            if sample_in or seg_in:
                kept.append((tr, slot0, slots, seg_ok))

        p = len(kept)
        m = max([2] + [int(k[2][-1]) + 1 for k in kept])  # padded slots per person, >= 2
        self.ids = _readonly(np.array([k[0].ped_id for k in kept], dtype=np.int64))
        self._slot0 = np.array([k[1] for k in kept], dtype=np.float64)  # (P,)
        self._last = np.array([int(k[2][-1]) for k in kept], dtype=np.int64)  # (P,) last slot
        present = np.zeros((p, m), dtype=bool)
        xy = np.zeros((p, m, 2), dtype=np.float64)
        all_slots = np.arange(m)
        for i, (tr, _, slots, _) in enumerate(kept):
            world = dataset_to_world(tr.xy, offset, offset_yaw_rad)  # (N, 2)
            present[i, slots] = True
            # Sample slots hold the sample exactly (frac = 0). Gap slots hold the straight line
            # across the gap and padding slots the last sample: finite, plausible values for
            # people who are not visible, which are never reported as observations.
            before = np.searchsorted(slots, all_slots, side="right") - 1  # sample at or before
            after = np.minimum(before + 1, len(slots) - 1)
            span = np.maximum(slots[after] - slots[before], 1)
            frac = np.clip((all_slots - slots[before]) / span, 0.0, 1.0)[:, None]
            xy[i] = world[before] + frac * (world[after] - world[before])
        seg_valid = present[:, :-1] & present[:, 1:]  # (P, M-1)
        seg_vel = (xy[:, 1:] - xy[:, :-1]) / self.seconds_per_step  # (P, M-1, 2) m/s

        # Heading per segment: direction of motion on moving segments, held (forward-filled)
        # across standing and gap segments, and back-filled before the first move. A person who
        # never moves faces the dataset's +x axis.
        moving = seg_valid & (np.linalg.norm(seg_vel, axis=-1) > STILL_SPEED_MPS)
        raw = np.arctan2(seg_vel[..., 1], seg_vel[..., 0])
        ar = np.broadcast_to(np.arange(m - 1), moving.shape)
        last_move = np.maximum.accumulate(np.where(moving, ar, -1), axis=1)
        first_move = np.argmax(moving, axis=1)[:, None]
        src = np.where(last_move >= 0, last_move, first_move)
        heading = np.take_along_axis(raw, src, axis=1)
        heading[~moving.any(axis=1)] = offset_yaw_rad

        self._present = _readonly(present)
        self._xy = _readonly(xy)
        self._seg_valid = _readonly(seg_valid)
        self._seg_vel = _readonly(seg_vel)
        self._heading = _readonly(heading)
        self._rows = np.arange(p)

        self._hide_after = np.full(p, np.inf)
        for ped, t in (hide_after_s or {}).items():
            hit = np.flatnonzero(self.ids == ped)
            if hit.size == 0:
                raise ValueError(
                    f"PeopleReplay: hide_after_s names ped_id {ped}, who is not in the window "
                    f"[{self.start_s}, {self.start_s + self.duration_s}] s of {tracks.name}"
                )
            self._hide_after[hit[0]] = float(t)

        # Time span of each kept person in episode time (s): first and last sample instants.
        self.first_seen_s = _readonly(self._slot0 * self.seconds_per_step - self.start_s)
        self.last_seen_s = _readonly((self._slot0 + self._last) * self.seconds_per_step - self.start_s)

    @property
    def n_people(self) -> int:
        return int(self.ids.size)

    @property
    def end_s(self) -> float:
        """Dataset time (s) of the end of the window, start_s + duration_s."""
        return self.start_s + self.duration_s

    def index_of(self, ped_id: int) -> int:
        """Row of `ped_id` in the (P,) arrays; KeyError if that person is not in the window."""
        hit = np.flatnonzero(self.ids == ped_id)
        if hit.size == 0:
            raise KeyError(f"ped_id {ped_id} is not in this replay's window")
        return int(hit[0])

    def _eval(self, t_s: np.ndarray, tracked: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Evaluate at episode times t_s (T,): xy (T,P,2), vel (T,P,2), heading (T,P), visible (T,P).

        One code path for `state` and `states`: positions and visibility bit-identical, velocities as
        `tracked` says (the class docstring).
        """
        t = np.asarray(t_s, dtype=np.float64)[:, None]  # (T, 1)
        u = (self.start_s + t) / self.seconds_per_step - self._slot0  # (T, P) steps since 1st sample
        near = np.round(u)
        u = np.where(np.abs(u - near) <= _SNAP_STEPS, near, u)
        last = self._last  # (P,)
        in_span = (u >= 0) & (u <= last)
        uc = np.clip(u, 0, last)
        j = np.minimum(np.floor(uc), np.maximum(last - 1, 0)).astype(np.int64)  # segment (T, P)
        alpha = (uc - j)[..., None]
        rows = self._rows
        # (1 - a) p0 + a p1 is exact at both ends (a = 0 and a = 1) and gives exactly the mean of
        # the two samples at a = 0.5 (halving is exact in floating point).
        xy = (1.0 - alpha) * self._xy[rows, j] + alpha * self._xy[rows, j + 1]

        is_sample = uc == np.floor(uc)
        k = uc.astype(np.int64)  # the sample's slot where is_sample (uc >= 0, so a floor)
        seg_ok = self._seg_valid[rows, j]
        visible = in_span & np.where(is_sample, self._present[rows, k], seg_ok)
        visible &= t <= self._hide_after

        # Velocity segment: between samples, the segment j; at a sample k, the segment leaving it,
        # or, at a track's end or before a gap, the one arriving at it; none for a lone sample.
        # `tracked`: at a sample only the arriving segment (none at a first sample or after a gap).
        n_seg = self._seg_valid.shape[1]
        j_out = np.minimum(k, n_seg - 1)
        j_in = np.maximum(k - 1, 0)
        out_ok = self._seg_valid[rows, j_out]
        in_ok = (k >= 1) & self._seg_valid[rows, j_in]
        jv = np.where(is_sample, np.where(out_ok, j_out, np.where(in_ok, j_in, j)), j)
        has_vel = np.where(is_sample, out_ok | in_ok, seg_ok) & visible
        heading = self._heading[rows, jv]
        if tracked:
            jv = np.where(is_sample, j_in, j)
            has_vel = np.where(is_sample, in_ok, seg_ok) & visible
        vel = np.where(has_vel[..., None], self._seg_vel[rows, jv], 0.0)
        return xy, vel, heading, visible

    def state(self, t_s: float) -> PeopleState:
        """People at episode time t_s (s); arrays (P, ...) as in `PeopleState`, read-only."""
        xy, vel, heading, visible = self._eval(np.array([t_s], dtype=np.float64))
        return PeopleState(
            t_s=float(t_s),
            xy=_readonly(xy[0]),
            vel=_readonly(vel[0]),
            heading_rad=_readonly(heading[0]),
            visible=_readonly(visible[0]),
        )

    def states(self, t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """History query at episode times t_s (T,) s: xy (T, P, 2) m, vel (T, P, 2) m/s, visible (T, P).

        Positions and visibility equal, element for element, `state`'s at each instant; velocities
        are the tracked ones (the class docstring): at a sample instant the segment arriving there,
        zero at a person's first sample and after a gap, since nothing has been seen to move yet.
        """
        t = np.asarray(t_s, dtype=np.float64)
        if t.ndim != 1:
            raise ValueError(f"states: t_s must have shape (T,), got {t.shape}")
        xy, vel, _, visible = self._eval(t, tracked=True)
        return xy, vel, visible


def dataset_to_world(xy: np.ndarray, offset_xy: np.ndarray, offset_yaw_rad: float) -> np.ndarray:
    """(N, 2) dataset-frame points in the world: R(offset_yaw) @ xy + offset_xy, as people.offset moves
    the replayed people (and `twin.scenes` a recording's obstacles with them)."""
    c, s_ = math.cos(offset_yaw_rad), math.sin(offset_yaw_rad)
    return np.asarray(xy, dtype=np.float64) @ np.array([[c, -s_], [s_, c]]).T + np.asarray(offset_xy, dtype=np.float64)


def offstage_xy(n: int) -> np.ndarray:
    """(n, 2) parking positions (m) for people who are not visible: distinct, 3 m apart, 10 km away."""
    i = np.arange(n, dtype=np.float64)
    return np.stack([OFFSTAGE_X0_M + OFFSTAGE_PITCH_M * i, np.full(n, OFFSTAGE_Y_M)], axis=1)


class PeopleBodies:
    """Writes people's poses into MuJoCo: the only writer of their mocap poses and limb geom poses.

    mocap_ids: (P,) the mocap index (`model.body_mocapid[body_id]`) of person i's body, in the
    replay's order. person_geoms: (P, G) each person's geoms in the figure's `parts` order.
    figure: the people's `twin.body` figure, which turns a person's position and heading into their
    body's pose and their limbs' (the limbs' geom poses in the body, `model.geom_pos`/`geom_quat`).
    Visible people are placed; the others are parked off stage at `offstage_xy`, so neither the
    lidar (12 m) nor contacts can reach them. Their people-group geoms then move to
    `names.GROUP_PARKED`: out of reach they change no scan, but `mj_multiRay` would still bound every
    one of them for every scan (in a UNIV world most people are parked at any time); in that group
    the rays skip them at no cost. The model's groups are written when someone enters or leaves, so
    a world reused by another episode is right after its first pose. States must come in time order
    (a legged figure's gait integrates them).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        mocap_ids: np.ndarray,
        person_geoms: np.ndarray,
        figure: Figure,
    ) -> None:
        ids = np.asarray(mocap_ids)
        if ids.ndim != 1 or (ids.size and not np.issubdtype(ids.dtype, np.integer)):
            raise ValueError(f"PeopleBodies: mocap_ids must be a (P,) integer array, got {ids.dtype} {ids.shape}")
        if ids.size and (ids.min() < 0 or ids.max() >= model.nmocap):
            raise ValueError(f"PeopleBodies: mocap_ids must lie in [0, {model.nmocap}), got {ids.tolist()}")
        if np.unique(ids).size != ids.size:
            raise ValueError(f"PeopleBodies: mocap_ids must be distinct, got {ids.tolist()}")
        geoms_of = np.asarray(person_geoms, dtype=np.int64).reshape(ids.size, len(figure.parts))
        self._data = data
        self._model = model
        self._figure = figure
        self._ids = ids.astype(np.int64)
        # each person's geoms in the people group (those the lidar sees; parked by an earlier episode of a
        # reused world) and whose they are
        scanned = np.isin(model.geom_group[geoms_of], (names.GROUP_PEOPLE, names.GROUP_PARKED))
        self._geoms, self._owner = geoms_of[scanned], np.nonzero(scanned)[0]
        self._grouped: np.ndarray | None = None  # the visibility the model's groups were last set for
        p = ids.size
        self._offstage = np.concatenate([offstage_xy(p), np.zeros((p, 1))], axis=1)  # (P, 3)
        self._identity = np.tile([1.0, 0.0, 0.0, 0.0], (p, 1))  # (P, 4) w x y z
        # rows written at every substep, through views where they are evenly laid out (the world adds
        # people one after another) rather than by fancy indexing
        self._body_pos = _Rows(data.mocap_pos, self._ids[:, None])
        self._body_quat = _Rows(data.mocap_quat, self._ids[:, None])
        limbs = geoms_of[:, list(figure.limbs)]
        self._limb_pos, self._limb_quat = _Rows(model.geom_pos, limbs), _Rows(model.geom_quat, limbs)
        # the limbs that can touch the robot (the world leaves the others out of contacts) swing at every
        # substep; the others, and all of an intangible crowd, only at control steps, where rays look
        touching = (model.geom_contype[limbs] != 0) | (model.geom_conaffinity[limbs] != 0)
        self._swinging = np.flatnonzero(touching.any(axis=0)) if p else np.zeros(0, np.int64)
        self._limb_geoms = limbs
        self._swing_rows = np.zeros(0, np.int64)  # the geoms posed at every substep of this interval
        self._end: PeopleState | None = None  # the last interval's end, and its poses (`_place`)
        self._placed_end: tuple | None = None
        self._buffers: dict[str, np.ndarray] = {}

    def _place(self, state: PeopleState) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]:
        """Body positions (P, 3) and quaternions (P, 4), parked people off stage, and the limbs' local
        geom poses (P J, 3) and (P J, 4) (None without limbs)."""
        if state.xy.shape != (self._ids.size, 2):
            raise ValueError(f"PeopleBodies: state has {state.xy.shape[0]} people, bodies {self._ids.size}")
        pose = self._figure.poses(state.t_s, state.xy, state.heading_rad, state.visible)
        vis = state.visible[:, None]
        pos, quat = np.where(vis, pose.pos, self._offstage), np.where(vis, pose.quat, self._identity)
        if pose.limb_pos is None:
            return pos, quat, None, None
        return pos, quat, pose.limb_pos.reshape(-1, 3), pose.limb_quat.reshape(-1, 4)

    def apply(self, state: PeopleState) -> None:
        """Write state's poses into data.mocap_pos / data.mocap_quat and the limbs' geom poses (call
        mj_kinematics after)."""
        self._write(self._place(state), state.visible)

    def _write(self, placed: tuple, visible: np.ndarray) -> None:
        pos, quat, limb_pos, limb_quat = placed
        self._data.mocap_pos[self._ids] = pos
        self._data.mocap_quat[self._ids] = quat
        if limb_pos is not None:
            self._limb_pos.write(limb_pos)
            self._limb_quat.write(limb_quat)
        if self._grouped is None or not np.array_equal(self._grouped, visible):
            on = visible[self._owner]
            self._model.geom_group[self._geoms] = np.where(on, names.GROUP_PEOPLE, names.GROUP_PARKED)
            self._grouped = visible.copy()

    def begin_interval(
        self, start: PeopleState, end: PeopleState, fracs: np.ndarray, near: np.ndarray | None = None
    ) -> None:
        """Prepare `place(k)` for one control interval, from `start` to `end`: people a fraction
        `fracs[k]` through it (increasing, in (0, 1]; at 1, exactly `end`). `near` (P,) bool: whose
        limbs can touch the robot in the interval (`near`; None: anyone's); the others' limbs take
        their new pose at its end, where rays and metrics look at them.

        Between two control steps people move linearly from their start to their end poses,
        which is exact for a capsule when the interval lies within one sample segment (the replay
        is linear there); a legged figure also turns and swings its limbs from their start to their
        end angles (normalised linear interpolation of the quaternions, linear of the limbs'
        centres). Someone who appears or leaves during the interval does so at its end. The poses
        inside the interval are worked out here at once, so that a physics substep only copies its
        own into MuJoCo (a legged crowd's poses at every substep, one by one, cost more than the
        physics of its limbs).
        """
        f = np.asarray(fracs, dtype=np.float64)
        inside = int(np.searchsorted(f, 1.0))  # the fractions before the end
        # the end's poses, kept: the next interval starts from this one's end
        placed = self._placed_end if start is self._end and self._placed_end is not None else self._place(start)
        self._end, self._placed_end = end, self._place(end)
        self._inside = inside
        if inside == 0:
            return
        inner = f[:inside, None, None]
        (pos0, quat0, limb_pos0, limb_quat0), (pos1, quat1, limb_pos1, limb_quat1) = placed, self._placed_end
        both = (start.visible & end.visible)[:, None]
        self._at_pos = pos0 + inner * (np.where(both, pos1, pos0) - pos0)  # (S, P, 3)
        if self._figure.limbs:
            # the body's and the swinging limbs' quaternions, interpolated together: (S, N, 4), N = P + P J',
            # each divided by its norm, |q0 + f dq|^2 = |q0|^2 + f (2 q0.dq + f |dq|^2), a quadratic in f
            p, j = self._ids.size, len(self._figure.limbs)
            chosen = np.flatnonzero(both[:, 0] if near is None else both[:, 0] & near)
            self._swing_rows = self._limb_geoms[chosen][:, self._swinging].reshape(-1)
            sw_pos0, sw_pos1, sw_quat0, sw_quat1 = (
                a.reshape(p, j, -1)[chosen][:, self._swinging].reshape(-1, a.shape[1])
                for a in (limb_pos0, limb_pos1, limb_quat0, limb_quat1)
            )
            q0 = np.concatenate([quat0, sw_quat0])
            dq = np.concatenate([np.where(both, _near(quat0, quat1), quat0), _near(sw_quat0, sw_quat1)]) - q0
            q = self._buffer("quat", (inside, *q0.shape))
            np.multiply(inner, dq, out=q)
            q += q0
            f2 = f[:inside, None]
            norm = (2 * np.einsum("ij,ij->i", q0, dq) + f2 * np.einsum("ij,ij->i", dq, dq)) * f2
            norm += np.einsum("ij,ij->i", q0, q0)
            np.sqrt(norm, out=norm)
            q /= norm[:, :, None]
            self._at_quat = q
            self._at_swing_pos = sw_pos0 + inner * (sw_pos1 - sw_pos0)  # (S, chosen J', 3)

    def near(self, start: PeopleState, end: PeopleState, xy: np.ndarray, radius_m: float) -> np.ndarray:
        """(P,) bool: the people on stage through the interval whose path from `start` to `end` may come
        within `radius_m` of `xy` (their distance at the start, less how far they go)."""
        d = np.linalg.norm(start.xy - xy, axis=1) - np.linalg.norm(end.xy - start.xy, axis=1)
        return start.visible & end.visible & (d <= radius_m)

    def _buffer(self, name: str, shape: tuple[int, ...]) -> np.ndarray:
        """A scratch array kept across intervals (a fresh one per interval would be paged in anew each time)."""
        b = self._buffers.get(name)
        if b is None or b.shape != shape:
            b = self._buffers[name] = np.empty(shape)
        return b

    def place(self, k: int) -> None:
        """Place people at `fracs[k]` of the interval `begin_interval` prepared."""
        if k >= self._inside:
            self._write(self._placed_end, self._end.visible)
            return
        self._body_pos.write(self._at_pos[k])
        if self._figure.limbs:
            p = self._ids.size
            self._body_quat.write(self._at_quat[k, :p])
            if self._swing_rows.size:
                self._model.geom_pos[self._swing_rows] = self._at_swing_pos[k]
                self._model.geom_quat[self._swing_rows] = self._at_quat[k, p:]


class _Rows:
    """Rows of a MuJoCo array, (P, J) of them, written as one (P J, k) block: through a strided view
    when they lie evenly (person i's J rows at first + i * stride .. + J - 1), else by index."""

    def __init__(self, array: np.ndarray, rows: np.ndarray) -> None:
        self._array, self._index, self._view = array, rows.reshape(-1), None
        p, j = rows.shape
        if p == 0 or j == 0:
            return
        first = int(rows[0, 0])
        stride = int(rows[1, 0] - first) if p > 1 else j
        if stride >= j and np.array_equal(rows, first + stride * np.arange(p)[:, None] + np.arange(j)):
            row, item = array.strides
            self._view = np.lib.stride_tricks.as_strided(
                array[first:], shape=(p, j, array.shape[1]), strides=(stride * row, row, item)
            )

    def write(self, values: np.ndarray) -> None:
        if self._view is not None:
            self._view[...] = values.reshape(self._view.shape)
        else:
            self._array[self._index] = values


def _near(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """q1, or -q1 where that is nearer q0 (the same turn, the short way round for interpolation)."""
    return np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0, -q1, q1)


def _unit(q: np.ndarray) -> np.ndarray:
    return q / np.sqrt(np.sum(q * q, axis=1, keepdims=True))


def replay_of(
    scenario: Scenario, scenario_path: Path, data_dir: Path | None, tracks: TrackSet | None = None
) -> PeopleReplay | None:
    """The scenario's people as a replay (None without people), its file checked against the scenario:
    `start_s` within the recording, `exclude_ids` among its ids, somebody on stage. Raises FieldError
    (and DataDirError, DatasetError) naming what is wrong; `twin check` runs it too. `tracks`: the
    people file already read (the bench reads each file once per worker)."""
    p = scenario.people
    if p is None:
        return None
    if tracks is None:
        tracks = read_recording(list(scenario_mod.people_paths(scenario, scenario_path, data_dir)), p.format)
    source = "people.dataset" if p.dataset is not None else "people.file"
    length_s = (tracks.last_frame - tracks.first_frame) / tracks.frame_step * p.seconds_per_step
    if p.start_s > length_s:
        raise scenario_mod.FieldError(
            ("people", "start_s"),
            (
                f"{p.start_s:g} s is past the end of {tracks.name} ({length_s:g} s at seconds_per_step "
                f"{p.seconds_per_step:g}): nobody would be replayed; give a start_s in [0, {length_s:g}]"
            ),
        )
    unknown = sorted(set(p.exclude_ids) - {tr.ped_id for tr in tracks.tracks})
    if unknown:
        raise scenario_mod.FieldError(
            ("people", "exclude_ids"),
            (f"{unknown} are not pedestrian ids of {tracks.name} (the {source}); check the ids"),
        )
    if p.exclude_ids:
        tracks = dataclasses.replace(tracks, tracks=tuple(tr for tr in tracks.tracks if tr.ped_id not in p.exclude_ids))
    replay = PeopleReplay(
        tracks,
        seconds_per_step=p.seconds_per_step,
        start_s=p.start_s,
        duration_s=scenario.people_duration_s,
        offset_xy=(p.offset.x, p.offset.y),
        offset_yaw_rad=p.offset.yaw_rad,
    )
    if replay.n_people == 0:
        raise scenario_mod.FieldError(
            ("people", "start_s"),
            (
                f"nobody of {tracks.name} is on stage in its [{p.start_s:g}, {replay.end_s:g}] s (the recording "
                f"spans 0 - {length_s:g} s); choose another start_s or duration_s"
            ),
        )
    return replay
