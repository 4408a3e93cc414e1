"""Headless video: one renderer for live episodes (`twin run --video`) and for logs (`twin render`).

Pipeline, the same for both sources:

    control-step Snapshot (world-frame poses, plan, predictions, scan hits; nothing else)
      -> Video: frames at the video rate, poses interpolated between control steps
      -> SceneRenderer: a private MjData posed from the snapshot, mujoco.Renderer offscreen (once
         a frame), overlays (twin.overlays) in its scene past the model's geoms (rewritten only
         where they changed since the last frame), caption drawn into the pixels
      -> VideoWriter: H.264 yuv420p MP4 through imageio-ffmpeg, fed from a thread of its own,
         temporary name, renamed when complete

Rendering is an observer: it reads the episode's state and writes only into its own model copy
and MjData, so an episode ends in the same physics state with and without a video.

Frame times. Frame k shows simulation time k / fps, for every k with k / fps <= T (T = the last
control step): floor(T * fps) + 1 frames, the first at t = 0 and the last at T when T is on the
frame grid, so the video clock equals simulation time. Between control steps the robot's and the
people's poses are interpolated linearly (yaw along the shorter arc). That is what physics did
for the people (they move linearly between control steps) and is within millimetres for the
robot at 0.7 m/s. Everything the planner produced (plan, samples, predictions, the scan) is held
from the last control step, as it was in effect until the next one.

The OpenGL backend must be chosen before mujoco is imported (`twin.gl.select_backend`).
"""

from __future__ import annotations

import colorsys
import copy
import math
import queue
import threading
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from twin import interrupts, names, outputs, overlays
from twin.body import SKIN_RGBA, figure_of
from twin.people import PeopleBodies, PeopleState
from twin.scenario import Box, Cylinder, Scenario, Wall
from twin.world import World

if TYPE_CHECKING:
    from twin.episode import Episode, StepView
    from twin.logread import LogContents

CAMERAS = ("overview", "topdown", "chase")
DEFAULT_FPS = 20.0
MAX_SIZE_PX = 4096

OVERVIEW_ELEVATION_DEG = -50.0
OVERVIEW_PEOPLE_RANGE_M = 6.0  # people at t = 0 within this distance of the start-goal segment are fitted in
OVERVIEW_PAD_M = 1.0
TOPDOWN_HALF_HEIGHT_M = 5.0  # the top-down view shows +-5 m around the robot vertically (more horizontally)
TOPDOWN_CAMERA_HEIGHT_M = 20.0  # above everything in the scene; orthographic, so it sets no scale
CHASE_DISTANCE_M, CHASE_ELEVATION_DEG, CHASE_AHEAD_M, CHASE_LOOKAT_Z_M = 7.5, -52.0, 1.5, 0.0
GOLDEN_TURN = (math.sqrt(5.0) - 1.0) / 2.0  # hue step between consecutive ids (person_rgba)

# Overlay budgets. Software GL pays per geom (a draw call each; capsules most), so polylines are
# decimated and the scan thinned (benchmarks/render.py measures what overlays cost).
MAX_SAMPLES = 16  # sampled trajectories per frame; twin.recording.Recorder's max_samples default (a test checks)
MAX_SAMPLE_POINTS = 7  # points per drawn sample
MAX_POINTS_PER_PATH = 13  # points per drawn plan and prediction
MAX_TRAIL_POINTS = 400
MAX_SCAN_POINTS = 400  # lidar returns drawn, evenly thinned (an 800-beam scan rarely has more)
EPS_S = 1e-9
QUEUE_FRAMES = 4  # frames rendered ahead of ffmpeg at most (0.9 MB each at 640x480)


@dataclass(frozen=True)
class VideoOptions:
    """What a video looks like. Sizes in pixels, even (H.264 yuv420p needs it; see `even_size`)."""

    camera: str = "overview"
    fps: float = DEFAULT_FPS
    width: int = 640
    height: int = 480
    overlays: bool = True  # overlay geometry and the caption
    crf: int = 23  # x264 constant rate factor: 0 lossless ... 51 worst; 23 is x264's default
    preset: str = "veryfast"  # x264 speed/size trade-off

    def __post_init__(self) -> None:
        if self.camera not in CAMERAS:
            raise ValueError(f"camera {self.camera!r}: choose one of {', '.join(CAMERAS)}")
        if not (math.isfinite(self.fps) and 0 < self.fps <= 240):
            raise ValueError(f"fps must be in (0, 240], got {self.fps}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if not 16 <= value <= MAX_SIZE_PX or value % 2:
                raise ValueError(
                    f"{name} must be an even number of pixels in [16, {MAX_SIZE_PX}], got {value} "
                    "(H.264 yuv420p needs even sizes; twin.render.even_size rounds down)"
                )
        if not 0 <= self.crf <= 51:
            raise ValueError(f"crf must be in [0, 51], got {self.crf}")


def person_rgba(ped_id: int, cloth: str = "shirt") -> np.ndarray:
    """A person's colour from their dataset id: hues a golden-ratio turn apart (neighbouring ids look
    different), muted so that the overlays stay readable. E.g. id 0: hue 0, (0.8, 0.36, 0.36, 1).
    `cloth` is the body part's (`twin.body.Part`): a shirt in that colour, trousers a darker shade of
    it, skin the same for everyone."""
    if cloth == "skin":
        return np.array(SKIN_RGBA)
    value = 0.8 if cloth == "shirt" else 0.4
    r, g, b = colorsys.hsv_to_rgb((ped_id * GOLDEN_TURN) % 1.0, 0.55, value)
    return np.array([r, g, b, 1.0])


def even_size(width: int, height: int) -> tuple[int, int]:
    """The largest even sizes not above (width, height): yuv420p stores colour at half resolution."""
    return width - width % 2, height - height % 2


@dataclass(frozen=True)
class Snapshot:
    """What one control step contributes to the video, all in the world frame (m, rad).

    People are in the renderer's body order (P); the other arrays come from PlanInfo and the scan.
    Its arrays are never changed in place once made (`Snapshots` copies what it takes): the renderer
    keeps what it drew from them while the same arrays come back (SceneRenderer._draw_overlays).
    """

    t_s: float
    base_pos: np.ndarray  # (3,) robot base body position
    base_quat: np.ndarray  # (4,) robot base body orientation, w x y z
    velocity: np.ndarray  # (2,) measured v_mps, w_radps
    people_xy: np.ndarray  # (P, 2)
    people_heading_rad: np.ndarray  # (P,)
    people_visible: np.ndarray  # (P,) bool
    plan_world: np.ndarray | None = None  # (T', 3) x, y, yaw
    samples_world: np.ndarray | None = None  # (K, T', >=2) only x, y are drawn
    predictions_world: np.ndarray | None = None  # (H, T', 2)
    scan_hits_world: np.ndarray | None = None  # (M, 2) lidar returns


def interpolate(a: Snapshot, b: Snapshot, frac: float) -> Snapshot:
    """The poses a fraction `frac` in [0, 1] of the way from a to b; everything else held from a."""
    if frac <= 0.0:
        return a
    qa, qb = a.base_quat, b.base_quat
    qb = qb if float(np.dot(qa, qb)) >= 0 else -qb  # the shorter way round
    q = (1 - frac) * qa + frac * qb
    both = a.people_visible & b.people_visible
    xy = np.where(both[:, None], (1 - frac) * a.people_xy + frac * b.people_xy, a.people_xy)
    turn = (b.people_heading_rad - a.people_heading_rad + math.pi) % (2 * math.pi) - math.pi
    heading = np.where(both, a.people_heading_rad + frac * turn, a.people_heading_rad)
    return replace(
        a,
        t_s=a.t_s + frac * (b.t_s - a.t_s),
        base_pos=(1 - frac) * a.base_pos + frac * b.base_pos,
        base_quat=q / np.linalg.norm(q),
        people_xy=xy,
        people_heading_rad=heading,
    )


def yaw_of(quat: np.ndarray) -> float:
    """Heading (rad) of a w x y z quaternion: the direction of its x axis in the ground plane."""
    w, x, y, z = (float(v) for v in quat)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def scan_hits_world(
    pose_world: np.ndarray, origin_robot: np.ndarray, angles_rad: np.ndarray, ranges_m: np.ndarray
) -> np.ndarray:
    """Lidar returns (M, 2) in the world frame; beams without a return (+-inf) are dropped.

    pose_world: (3,) x, y, yaw of the robot when the scan was taken; origin_robot: (2,) the beams'
    origin and angles_rad: (R,) their directions, both in the robot frame; ranges_m: (R,).
    """
    hit = np.isfinite(ranges_m)
    r, a = ranges_m[hit], angles_rad[hit]
    local = origin_robot + np.stack([r * np.cos(a), r * np.sin(a)], axis=-1)
    c, s = math.cos(pose_world[2]), math.sin(pose_world[2])
    return pose_world[:2] + local @ np.array([[c, s], [-s, c]])


# ---- cameras ----------------------------------------------------------------------------------


def camera_axes(azimuth_deg: float, elevation_deg: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """forward, up, right of a MuJoCo free camera (the conventions of mjv_updateScene)."""
    az, el = math.radians(azimuth_deg), math.radians(elevation_deg)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    up = np.array([-math.sin(el) * math.cos(az), -math.sin(el) * math.sin(az), math.cos(el)])
    return forward, up, np.cross(forward, up)


def fit_distance(
    lookat: np.ndarray,
    azimuth_deg: float,
    elevation_deg: float,
    points: np.ndarray,
    fovy_deg: float,
    aspect: float,
    fill: float = 0.92,
) -> float:
    """The smallest camera distance (m) at which all `points` (N, 3) lie within `fill` of the frame."""
    forward, up, right = camera_axes(azimuth_deg, elevation_deg)
    tan_v = math.tan(math.radians(fovy_deg) / 2) * fill
    tan_h = tan_v * aspect

    def fits(d: float) -> bool:
        rel = points - (lookat - d * forward)
        depth = rel @ forward
        if (depth <= 0.1).any():
            return False
        return bool((np.abs(rel @ right) <= tan_h * depth).all() and (np.abs(rel @ up) <= tan_v * depth).all())

    lo, hi = 0.1, 1.0
    while not fits(hi):
        hi *= 2
        if hi > 1e5:
            raise ValueError("fit_distance: points cannot be fitted into the view")
    for _ in range(40):  # bisection to well below a millimetre
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if fits(mid) else (mid, hi)
    return hi


def overview_points(scenario: Scenario, start_xy: np.ndarray, people_xy: np.ndarray) -> np.ndarray:
    """(N, 3) points the overview must show: start, goal, obstacles, people near the route at t = 0.

    start_xy: (2,); people_xy: (P', 2) positions of the people visible at t = 0. Padded by
    OVERVIEW_PAD_M on the ground and up to a person's height, so nothing touches the frame edge.
    """
    goal = np.array([scenario.goal.x, scenario.goal.y])
    xy = [start_xy, goal]
    for o in scenario.obstacles:
        if isinstance(o, Wall):
            xy.extend(np.array(p) for p in o.points)
        elif isinstance(o, Cylinder):
            xy.extend(np.array(o.center) + o.radius_m * np.array(d) for d in ((1, 1), (-1, -1)))
        elif isinstance(o, Box):
            half = float(np.hypot(*o.size)) / 2
            xy.extend(np.array(o.center) + half * np.array(d) for d in ((1, 1), (-1, -1)))
    if len(people_xy):
        xy.extend(people_xy[_segment_distance(people_xy, start_xy, goal) <= OVERVIEW_PEOPLE_RANGE_M])
    pts = np.array(xy, dtype=float)
    lo, hi = pts.min(axis=0) - OVERVIEW_PAD_M, pts.max(axis=0) + OVERVIEW_PAD_M
    height = scenario.people.height_m if scenario.people is not None else 1.7
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (0.0, height)])


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    u = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + u[:, None] * ab), axis=1)


class CameraRig:
    """Places a free `MjvCamera` for one of CAMERAS at each frame."""

    def __init__(self, mode: str, scenario: Scenario, fovy_deg: float, aspect: float) -> None:
        self.mode, self._scenario, self._fovy, self._aspect = mode, scenario, fovy_deg, aspect
        self._overview: tuple[np.ndarray, float, float] | None = None
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE

    def place(self, snap: Snapshot, first: Snapshot) -> mujoco.MjvCamera:
        """Aim the camera for `snap`; `first` is the episode's first snapshot (the overview fits to it)."""
        cam = self.camera
        if self.mode == "overview":
            if self._overview is None:
                self._overview = self._fit_overview(first)
            lookat, distance, azimuth = self._overview
            cam.lookat[:], cam.distance, cam.azimuth, cam.elevation = lookat, distance, azimuth, OVERVIEW_ELEVATION_DEG
        elif self.mode == "topdown":
            # orthographic and world-aligned (+x right, +y up): a map, positions read off the image
            # directly; its half-height is set through the model copy's fovy (SceneRenderer)
            cam.orthographic = 1
            cam.lookat[:] = [snap.base_pos[0], snap.base_pos[1], 0.0]
            cam.distance, cam.azimuth, cam.elevation = TOPDOWN_CAMERA_HEIGHT_M, 90.0, -90.0
        else:
            yaw = yaw_of(snap.base_quat)
            ahead = CHASE_AHEAD_M * np.array([math.cos(yaw), math.sin(yaw)])
            cam.lookat[:] = [snap.base_pos[0] + ahead[0], snap.base_pos[1] + ahead[1], CHASE_LOOKAT_Z_M]
            cam.distance, cam.azimuth, cam.elevation = CHASE_DISTANCE_M, math.degrees(yaw), CHASE_ELEVATION_DEG
        return cam

    def _fit_overview(self, first: Snapshot) -> tuple[np.ndarray, float, float]:
        sc = self._scenario
        start = first.base_pos[:2]
        goal = np.array([sc.goal.x, sc.goal.y])
        route = goal - start
        # looking across the route, so that it runs left to right
        azimuth = math.degrees(math.atan2(route[1], route[0])) + 90.0 if np.linalg.norm(route) > 1e-6 else 90.0
        pts = overview_points(sc, start, first.people_xy[first.people_visible])
        lookat = np.array([(pts[:, 0].min() + pts[:, 0].max()) / 2, (pts[:, 1].min() + pts[:, 1].max()) / 2, 0.0])
        return lookat, fit_distance(lookat, azimuth, OVERVIEW_ELEVATION_DEG, pts, self._fovy, self._aspect), azimuth


def project(scene: mujoco.MjvScene, points: np.ndarray, width: int, height: int) -> np.ndarray:
    """Pixel coordinates (N, 2) (column, row; row 0 at the top) of world points (N, 3) in a rendered frame.

    Uses the scene's OpenGL camera after `update_scene`, as `mjr_render` does without stereo: the
    average of the two eyes (`scene.camera[0]` alone is the left eye, ipd / 2 to the side).
    """
    glcam = mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])
    pos, forward, up = (np.asarray(v, dtype=float) for v in (glcam.pos, glcam.forward, glcam.up))
    right = np.cross(forward, up)
    rel = np.asarray(points, dtype=float) - pos
    if glcam.orthographic:
        x, y = rel @ right, rel @ up
    else:
        scale = glcam.frustum_near / (rel @ forward)
        x, y = scale * (rel @ right), scale * (rel @ up)
    half_h = (glcam.frustum_top - glcam.frustum_bottom) / 2
    mid_h = (glcam.frustum_top + glcam.frustum_bottom) / 2
    half_w = glcam.frustum_width / 2 if glcam.frustum_width > 0 else half_h * width / height
    u = (x - glcam.frustum_center) / half_w
    v = (y - mid_h) / half_h
    return np.stack([(u + 1) / 2 * width, (1 - v) / 2 * height], axis=-1)


# ---- rendering one frame ----------------------------------------------------------------------


@dataclass
class _Stats:
    """Running numbers for the caption, updated at control steps (identical live and from a log)."""

    path_m: float = 0.0
    min_person_m: float = math.inf
    last_xy: np.ndarray | None = None


class SceneRenderer:
    """Draws Snapshots of one world: a private model copy and MjData, `mujoco.Renderer`, overlays, caption."""

    def __init__(self, world: World, scenario: Scenario, options: VideoOptions, people_ids: np.ndarray) -> None:
        # A copy: the offscreen buffer size lives in the model, and nothing here may touch the
        # simulation's model or data.
        model = copy.copy(world.model)
        # each person in a colour of their own, the same for a dataset id in every video
        ids = np.asarray(people_ids, dtype=np.int64)
        if len(ids) != len(world.person_geoms):
            raise ValueError(f"{len(ids)} people ids for {len(world.person_geoms)} people in the world")
        for geoms, ped_id in zip(world.person_geoms, ids):
            for geom, part in zip(geoms, world.figure.parts):
                model.geom_rgba[geom] = person_rgba(int(ped_id), part.cloth)
        # a mesh's footprint boxes: the mesh itself is drawn (MuJoCo leaves fully transparent geoms out of
        # the scene; in the simulation's model they stay opaque, as the rays skip transparent ones)
        model.geom_rgba[world.undrawn_geoms, 3] = 0.0
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, options.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, options.height)
        if options.camera == "topdown":
            # for an orthographic free camera MuJoCo reads vis.global.fovy as the view's height in metres
            model.vis.global_.fovy = 2 * TOPDOWN_HALF_HEIGHT_M
        self.model, self.data = model, mujoco.MjData(model)
        self.options, self.scenario = options, scenario
        budget = MAX_TRAIL_POINTS + MAX_SCAN_POINTS + MAX_SAMPLES * MAX_SAMPLE_POINTS + MAX_POINTS_PER_PATH + 16
        people = len(world.person_mocap)
        self._max_geom = model.ngeom + budget + people * MAX_POINTS_PER_PATH
        self.renderer = mujoco.Renderer(model, options.height, options.width, max_geom=max(10000, self._max_geom))
        self.option = mujoco.MjvOption()  # groups 0-2 shown, robot collision geometry (3) hidden
        self.option.geomgroup[names.GROUP_OVERLAY] = 1 if options.overlays else 0
        self._bodies = PeopleBodies(
            model, self.data, world.person_mocap, world.person_geoms, figure_of(scenario)
        )  # its own gait
        self._people = people
        self._root_qpos = int(model.jnt_qposadr[model.body_jntadr[world.robot_root_body]])
        mujoco.mj_kinematics(model, self.data)
        # base body pose in its root body's frame (fixed), to turn a base pose into free-joint qpos
        self._root_in_base = _relative_pose(self.data, world.base_body, world.robot_root_body)
        self._lidar_z = float(self.data.site_xpos[world.lidar_site][2])
        self.rig = CameraRig(options.camera, scenario, float(model.vis.global_.fovy), options.width / options.height)
        self._caption = overlays.Caption(options.height) if options.overlays else None
        self._line_scale = options.height / 480
        self._drawn: _Drawn | None = None

    def close(self) -> None:
        self.renderer.close()

    def pose(self, snap: Snapshot) -> None:
        """Put the robot and the people of `snap` into this renderer's own MjData (kinematics only)."""
        m, d = self.model, self.data
        root_pos, root_quat = np.empty(3), np.empty(4)
        mujoco.mju_mulPose(root_pos, root_quat, snap.base_pos, snap.base_quat, *self._root_in_base)
        d.qpos[self._root_qpos : self._root_qpos + 3] = root_pos
        d.qpos[self._root_qpos + 3 : self._root_qpos + 7] = root_quat
        if self._people:
            self._bodies.apply(
                PeopleState(
                    snap.t_s,
                    snap.people_xy,
                    np.zeros_like(snap.people_xy),
                    snap.people_heading_rad,
                    snap.people_visible,
                )
            )
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)  # light positions and directions follow the kinematics

    def render(self, snap: Snapshot, first: Snapshot, trail_xy: np.ndarray, caption: list[str]) -> np.ndarray:
        """One RGB frame (H, W, 3) uint8 of `snap`; trail_xy: (N, 2) the robot's path so far."""
        self.pose(snap)
        self.renderer.update_scene(self.data, self.rig.place(snap, first), self.option)
        if self.option.geomgroup[names.GROUP_OVERLAY]:
            self._draw_overlays(snap, trail_xy)
        else:
            self._drawn = None  # the model's geoms may now reach past where the overlays began
        frame = self.renderer.render()
        if self._caption is not None:
            self._caption.draw(frame, caption)
        return frame

    def _draw_overlays(self, snap: Snapshot, trail_xy: np.ndarray) -> None:
        """The overlays after the model's geoms, in the order goal, trail, samples, predictions, plan, scan.

        `update_scene` rewrites only the model's geoms, so what the previous frame left past them is
        still there: the goal stays, the trail is rewritten from its first moved point (the last
        one, between control steps), and the rest, held from one control step to the next, stays
        while it comes from the same arrays. The geoms end up as a rebuild would write them (a test
        compares the pixels). The scene is the renderer's own: should anything else write past the
        model's geoms (a frame with more model geoms, another `update_scene`), the goal's first geom
        is no longer the one drawn, and everything is drawn again.
        """
        scn = self.renderer.scene
        o = overlays.SceneOverlay(scn, self._line_scale)
        drawn, start = self._drawn, scn.ngeom
        trail = overlays.lift(overlays.decimate(trail_xy, MAX_TRAIL_POINTS), overlays.TRAIL_Z_M)
        if drawn is None or drawn.start != start or _geom_key(scn.geoms[start]) != drawn.goal_key:
            sc = self.scenario
            o.goal(np.array([sc.goal.x, sc.goal.y]), sc.goal.tolerance_m)
            trail_start, same = scn.ngeom, 0
        else:
            trail_start, same = drawn.trail_start, _same_rows(drawn.trail, trail)
        kept = max(same - 1, 0)  # segment i joins points i and i + 1
        scn.ngeom = trail_start + kept
        o.polyline(trail[kept:], overlays.TRAIL_RGBA, 3.0)
        held = (snap.samples_world, snap.predictions_world, snap.plan_world, snap.scan_hits_world)
        trail_end = scn.ngeom
        if (
            drawn is not None
            and (drawn.start, drawn.trail_end) == (start, trail_end)
            and all(a is b for a, b in zip(drawn.held, held))
        ):
            scn.ngeom = drawn.end
        else:
            self._draw_held(o, snap)
        # geoms dropped at maxgeom (the budget rules it out) would leave holes: rebuild next time
        key = _geom_key(scn.geoms[start])
        self._drawn = None if o.dropped else _Drawn(start, key, trail, trail_start, trail_end, held, scn.ngeom)

    def _draw_held(self, o: overlays.SceneOverlay, snap: Snapshot) -> None:
        """What the planner and the scan of the last control step contribute (held until the next)."""
        if snap.samples_world is not None and len(snap.samples_world):
            for path in _chosen_samples(snap.samples_world):
                o.polyline(
                    overlays.lift(overlays.decimate(path[:, :2], MAX_SAMPLE_POINTS), overlays.SAMPLE_Z_M),
                    overlays.SAMPLE_RGBA,
                    1.5,
                )
        if snap.predictions_world is not None:
            for path in snap.predictions_world:
                o.polyline(
                    overlays.lift(overlays.decimate(path, MAX_POINTS_PER_PATH), overlays.PREDICTION_Z_M),
                    overlays.PREDICTION_RGBA,
                    3.0,
                )
        if snap.plan_world is not None and len(snap.plan_world) > 1:
            o.tube(
                overlays.lift(overlays.decimate(snap.plan_world[:, :2], MAX_POINTS_PER_PATH), overlays.PLAN_Z_M),
                overlays.PLAN_RGBA,
                0.03,
            )
        if snap.scan_hits_world is not None and len(snap.scan_hits_world):
            hits = overlays.decimate(snap.scan_hits_world, MAX_SCAN_POINTS)
            o.cubes(overlays.lift(hits, self._lidar_z), overlays.SCAN_RGBA, 0.025)


@dataclass(frozen=True)
class _Drawn:
    """The overlay geoms a frame left past the model's in the renderer's scene (SceneRenderer._draw_overlays)."""

    start: int  # the model's geoms: the overlays begin here
    goal_key: tuple  # what identifies the goal's first geom, at `start` (_geom_key)
    trail: np.ndarray  # (N, 3) the trail's points as drawn
    trail_start: int  # the goal's geoms end and the trail's begin here
    trail_end: int
    held: tuple  # the snapshot's arrays the rest was drawn from, referenced so that `is` stays sound
    end: int


def _geom_key(geom: mujoco.MjvGeom) -> tuple:
    """A scene geom's type, pose, size and colour: enough to tell whether it was written over."""
    return (int(geom.type), *geom.pos.tolist(), *geom.size.tolist(), *geom.rgba.tolist(), *geom.mat.ravel().tolist())


def _same_rows(a: np.ndarray, b: np.ndarray) -> int:
    """How many leading rows of a and b are equal."""
    n = min(len(a), len(b))
    differ = np.flatnonzero((a[:n] != b[:n]).any(axis=1))
    return int(differ[0]) if len(differ) else n


def _chosen_samples(samples: np.ndarray) -> np.ndarray:
    """At most MAX_SAMPLES of (K, T', >=2), evenly spread over K: the rule twin.recording uses for
    /plan/samples, so a video re-rendered from a log shows the very same samples."""
    k = len(samples)
    if k <= MAX_SAMPLES:
        return samples
    return samples[np.unique(np.linspace(0, k - 1, MAX_SAMPLES).round().astype(int))]


def _relative_pose(data: mujoco.MjData, body: int, root: int) -> tuple[np.ndarray, np.ndarray]:
    # root pose expressed in the body's frame: root = body * (body^-1 * root)
    inv_pos, inv_quat = np.empty(3), np.empty(4)
    mujoco.mju_negPose(inv_pos, inv_quat, data.xpos[body], data.xquat[body])
    pos, quat = np.empty(3), np.empty(4)
    mujoco.mju_mulPose(pos, quat, inv_pos, inv_quat, data.xpos[root], data.xquat[root])
    return pos, quat


# ---- frames at the video rate -------------------------------------------------------------------


class Video:
    """Turns control-step Snapshots (pushed in time order) into frames at `options.fps`, written to `writer`."""

    def __init__(self, renderer: SceneRenderer, writer: VideoWriter | None, label: str) -> None:
        self.renderer, self.writer, self.label = renderer, writer, label
        self.fps = renderer.options.fps
        self.frames = 0  # frames written so far; frame k shows t = k / fps
        self._first: Snapshot | None = None
        self._last: Snapshot | None = None
        self._trail = np.empty((0, 2))  # (N, 2) the robot's positions at the control steps so far
        self._stats = _Stats()
        self._goal = np.array([renderer.scenario.goal.x, renderer.scenario.goal.y])

    def push(self, snap: Snapshot) -> None:
        """Add the next control step; renders every frame that falls before it."""
        if self._last is not None:
            if snap.t_s <= self._last.t_s:
                raise ValueError(f"snapshots must come in time order: {snap.t_s} s after {self._last.t_s} s")
            a, span = self._last, snap.t_s - self._last.t_s
            while self.frames / self.fps < snap.t_s - EPS_S:
                frac = min(max((self.frames / self.fps - a.t_s) / span, 0.0), 1.0)
                self._emit(interpolate(a, snap, frac))
        self.record(snap)

    def record(self, snap: Snapshot) -> None:
        """Take the next control step into the trail and the caption's statistics, rendering nothing
        (`push` renders the frames before it; `still` the step itself)."""
        if self._first is None:
            self._first = snap
        self._update_stats(snap)
        self._trail = np.concatenate([self._trail, snap.base_pos[None, :2]])
        self._last = snap

    def still(self, snap: Snapshot | None = None) -> np.ndarray:
        """The frame (H, W, 3) of `snap` (default: the last control step taken) after the steps taken,
        written nowhere (a Gymnasium render())."""
        snap = snap if snap is not None else self._last
        if snap is None:
            raise ValueError("no control step to render")
        first = self._first if self._first is not None else snap
        return self.renderer.render(snap, first, self._trail_to(snap), self._caption(snap, snap.t_s))

    def finish(self) -> int:
        """Render the frame at the last control step if it lies on the frame grid; returns the frame count."""
        if self._last is not None:
            while self.frames / self.fps <= self._last.t_s + EPS_S:
                self._emit(self._last)
        return self.frames

    def _emit(self, snap: Snapshot) -> None:
        assert self._first is not None
        t = self.frames / self.fps
        frame = self.renderer.render(
            replace(snap, t_s=t) if snap.t_s != t else snap, self._first, self._trail_to(snap), self._caption(snap, t)
        )
        self.writer.write(frame)
        self.frames += 1

    def _trail_to(self, snap: Snapshot) -> np.ndarray:
        """(N + 1, 2) the control steps' positions and the frame's own."""
        return np.concatenate([self._trail, snap.base_pos[None, :2]])

    def _update_stats(self, snap: Snapshot) -> None:
        s, xy = self._stats, snap.base_pos[:2]
        if s.last_xy is not None:
            s.path_m += float(np.linalg.norm(xy - s.last_xy))
        s.last_xy = xy.copy()
        near = _nearest_person(snap)
        if near is not None:
            s.min_person_m = min(s.min_person_m, near)

    def _caption(self, snap: Snapshot, t: float) -> list[str]:
        s = self._stats
        near = _nearest_person(snap)
        goal = float(np.linalg.norm(snap.base_pos[:2] - self._goal))
        people = "no one near" if near is None else f"nearest person {near:.2f} m"
        closest = "" if math.isinf(s.min_person_m) else f"   min {s.min_person_m:.2f} m"
        return [
            f"{self.label}   t {t:6.2f} s   v {snap.velocity[0]:+.2f} m/s   w {snap.velocity[1]:+.2f} rad/s",
            f"goal {goal:.2f} m   {people}{closest}   path {s.path_m:.1f} m",
        ]


def _nearest_person(snap: Snapshot) -> float | None:
    """Centre distance (m) from the robot to the nearest visible person, None when nobody is visible."""
    vis = snap.people_visible
    if not vis.any():
        return None
    return float(np.min(np.linalg.norm(snap.people_xy[vis] - snap.base_pos[:2], axis=1)))


# ---- encoding -----------------------------------------------------------------------------------


class VideoWriter:
    """An H.264 (yuv420p) MP4 written through imageio-ffmpeg under a temporary name, renamed when complete.

    - Sizes must be even and are passed with macro_block_size=1, so ffmpeg never rescales frames
      (imageio-ffmpeg's default rescales them to multiples of 16, with only a log warning).
    - Frames go to ffmpeg from a thread of the writer's own, through a queue of QUEUE_FRAMES: the
      pipe write waits for ffmpeg without the GIL, so it overlaps rendering the next frame. An
      error there (ffmpeg gone) is raised by a later `write` or by `close`, and the file discarded.
    - ffmpeg runs in its own process group (imageio-ffmpeg does that), so Ctrl-C in a terminal
      reaches only Python, and Python's signal handlers run in the main thread only: an interrupt
      never stops imageio-ffmpeg's generator halfway through a frame (which kills ffmpeg and leaves
      an MP4 without its index). The main thread drives the generator only while the writer thread
      is stopped, with SIGINT/SIGTERM held back.
    - `close()` hands over every frame written, lets ffmpeg finish the file, checks that it is a
      complete MP4 and renames it. Used as a context manager, an interrupt (KeyboardInterrupt,
      SystemExit, twin.interrupts.Interrupted) also closes the file cleanly (a shorter, playable
      video); any other error discards it.
    Temporary names are twin.outputs': `.<name>.<pid>.tmp` next to the final file; a killed run's
    leftover is removed by the next writer of the same file.
    """

    def __init__(
        self, path: Path, width: int, height: int, fps: float, crf: int = 23, preset: str = "veryfast"
    ) -> None:
        import imageio_ffmpeg

        if width % 2 or height % 2:
            raise ValueError(f"video size {width}x{height} must be even (H.264 yuv420p); use render.even_size")
        self.path, self.width, self.height = Path(path), width, height
        self.path.parent.mkdir(parents=True, exist_ok=True)
        outputs.clean_stale_temps(self.path)  # what killed runs left (their pid is gone)
        self.tmp_path = outputs.temp_path(self.path)
        self.frames = 0
        self._gen = None
        try:
            self._gen = imageio_ffmpeg.write_frames(
                str(self.tmp_path),
                (width, height),
                fps=fps,
                codec="libx264",
                pix_fmt_in="rgb24",
                pix_fmt_out="yuv420p",
                quality=None,
                macro_block_size=1,
                ffmpeg_log_level="error",
                # -f mp4: the temporary name's suffix does not tell ffmpeg the container
                output_params=["-f", "mp4", "-crf", str(crf), "-preset", preset],
            )
            with interrupts.deferred():
                self._gen.send(None)  # starts ffmpeg
                self._queue: queue.Queue[np.ndarray | None] = queue.Queue(QUEUE_FRAMES)
                self._error: BaseException | None = None  # what stopped the writer thread's pipe
                self._dropping = False  # abort(): the writer thread drops what is still queued
                self._thread = threading.Thread(target=self._pipe, name=f"ffmpeg {self.path.name}", daemon=True)
                self._thread.start()
        except BaseException:
            self._kill()  # before the unlink: ffmpeg creates its output lazily, and would again
            self.tmp_path.unlink(missing_ok=True)
            raise
        self._open = True

    def write(self, frame: np.ndarray) -> None:
        """Append one frame (H, W, 3) uint8 RGB (copied: the caller may reuse its array)."""
        if frame.shape != (self.height, self.width, 3) or frame.dtype != np.uint8:
            raise ValueError(f"frame must be ({self.height}, {self.width}, 3) uint8, got {frame.shape} {frame.dtype}")
        if not self._open:
            raise ValueError(f"{self.path}: write after close or abort")  # nobody would take the frame
        if self._error is not None:
            raise self._error
        self._queue.put(np.array(frame, order="C"))
        self.frames += 1

    def _pipe(self) -> None:
        # the writer thread: queued frames into ffmpeg until None; after an error or an abort the
        # rest is taken and dropped, so that a put in the main thread never waits for ever
        while (frame := self._queue.get()) is not None:
            if self._error is None and not self._dropping:
                try:
                    self._gen.send(frame)
                except BaseException as e:  # imageio-ffmpeg's OSError with ffmpeg's own message, among them
                    self._error = e

    def _stop_thread(self) -> None:
        """Wait until the writer thread has taken every queued frame and ended."""
        self._queue.put(None)
        self._thread.join()

    def close(self) -> Path:
        """Finish the file (waits for ffmpeg), check it, and move it to its final name.

        Signals that arrive meanwhile are handled once the file is under its final name.
        """
        if not self._open:
            return self.path
        self._open = False
        with interrupts.deferred():
            try:
                self._stop_thread()
                if self._error is not None:
                    raise self._error
                self._gen.close()  # GeneratorExit inside imageio-ffmpeg: close stdin, wait for ffmpeg
                if self.frames == 0 or not mp4_complete(self.tmp_path):
                    raise RuntimeError(f"ffmpeg did not finish {self.path} (no frames, or it was killed)")
                outputs.commit(self.tmp_path, self.path)
            finally:
                self.tmp_path.unlink(missing_ok=True)
        return self.path

    def abort(self) -> None:
        """Stop ffmpeg and delete the temporary file; nothing appears under the final name."""
        if not self._open:
            return
        self._open = False
        self._dropping = True
        # the writer thread finishes the frame it is piping (the generator runs in one thread at a
        # time), then ffmpeg is killed; an interrupt meanwhile would leave it running
        with interrupts.deferred(discard=True):
            try:
                self._stop_thread()
                self._kill()
            finally:
                self.tmp_path.unlink(missing_ok=True)

    def _kill(self) -> None:
        """Stop ffmpeg at once, if it was started (imageio-ffmpeg kills it on a BaseException)."""
        if self._gen is not None:
            try:
                self._gen.throw(_Abort())
            except (_Abort, StopIteration):
                pass

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, tb: TracebackType | None) -> None:
        if not _interrupt(kind) or (kind is not None and self.frames == 0):
            self.abort()  # an error, or stopped before the first frame: nothing worth keeping
            return
        with interrupts.deferred(discard=kind is not None):
            self.close()


def _interrupt(kind: type[BaseException] | None) -> bool:
    """No error, or a stop request (KeyboardInterrupt, SystemExit, twin.interrupts.Interrupted: the
    BaseExceptions that are not Exceptions): the video so far is worth finishing."""
    return kind is None or not issubclass(kind, Exception)


class _Abort(BaseException):
    """Thrown into imageio-ffmpeg's generator to make it kill ffmpeg."""


def mp4_complete(path: Path) -> bool:
    """True when `path` is a sequence of MP4 boxes that ends exactly at the end of the file and has
    a `moov` box (the index ffmpeg writes last; without it players cannot open the file)."""
    size = path.stat().st_size
    seen = set()
    with open(path, "rb") as f:
        pos = 0
        while pos < size:
            f.seek(pos)
            header = f.read(16)
            if len(header) < 8:
                return False
            length, kind = int.from_bytes(header[:4], "big"), header[4:8]
            if length == 1:
                if len(header) < 16:
                    return False
                length = int.from_bytes(header[8:16], "big")
            elif length == 0:
                length = size - pos  # the last box runs to the end of the file
            if length < 8:
                return False
            seen.add(kind)
            pos += length
    return pos == size and b"moov" in seen and b"mdat" in seen


# ---- sources ------------------------------------------------------------------------------------


class Snapshots:
    """Snapshots of an episode's StepViews, in order (the scan's hits are kept between scans)."""

    def __init__(self, lidar_every: int) -> None:
        self._lidar_every = lidar_every
        self._hits: np.ndarray | None = None

    def __call__(self, view: StepView) -> Snapshot:
        """A Snapshot of a StepView (reads the episode's data, writes nothing)."""
        world, obs, info = view.world, view.observation, view.info
        d = world.data
        if view.step % self._lidar_every == 0:  # a new scan was taken at this step
            self._hits = scan_hits_world(obs.pose_world, obs.scan_origin_robot, obs.scan_angles_rad, obs.scan_ranges_m)
        return Snapshot(
            t_s=view.t_s,
            base_pos=d.xpos[world.base_body].copy(),
            base_quat=d.xquat[world.base_body].copy(),
            velocity=np.array(obs.velocity, dtype=float),
            people_xy=np.array(view.people_xy, dtype=float),
            people_heading_rad=np.array(view.people_heading_rad, dtype=float),
            people_visible=np.array(view.people_visible, dtype=bool),
            plan_world=_copy(info.plan_world),
            samples_world=_copy(info.samples_world),
            predictions_world=_copy(info.predictions_world),
            scan_hits_world=self._hits,
        )


class LiveVideo:
    """The step observer for `twin run --video`: a Video fed from an episode's StepViews.

    Use as a context manager around `Episode.run(step_observers=(video,))`; on leaving, the last
    frame is rendered and the file finished (also after Ctrl-C or SIGTERM turned into an
    exception), or the temporary file is discarded after any other error.
    """

    def __init__(self, episode: Episode, path: Path, options: VideoOptions) -> None:
        self.snapshot = Snapshots(episode.scenario.lidar_every)
        renderer = SceneRenderer(episode.world, episode.scenario, options, episode.people_ids)
        try:
            writer = VideoWriter(path, options.width, options.height, options.fps, options.crf, options.preset)
        except BaseException:
            renderer.close()
            raise
        self.video = Video(renderer, writer, f"{episode.scenario.name} ({episode.scenario.planner.name})")

    def __call__(self, view: StepView) -> None:
        self.video.push(self.snapshot(view))

    @property
    def path(self) -> Path:
        return self.video.writer.path

    def __enter__(self) -> LiveVideo:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, tb: TracebackType | None) -> None:
        _finish(self.video, kind, error, tb)


def _finish(
    video: Video, kind: type[BaseException] | None, error: BaseException | None, tb: TracebackType | None
) -> None:
    # a normal end or an interrupt: last frame, then a clean close; any other error: discard
    try:
        if _interrupt(kind):
            with interrupts.deferred(discard=kind is not None):
                video.finish()
                video.writer.__exit__(kind, error, tb)
        else:
            video.writer.abort()
    except BaseException:
        video.writer.abort()
        raise
    finally:
        video.renderer.close()


def _copy(a: np.ndarray | None) -> np.ndarray | None:
    return None if a is None else np.array(a, dtype=float)


def log_snapshots(log: LogContents) -> Iterator[Snapshot]:
    """The Snapshots of a log read by `twin.logread.read_log`, in the body order of its world.

    People bodies are numbered as in the log's metadata (`people_ids`, body order), so a world
    built with that many people (`twin.world.build(scenario, len(log.people_ids))`) matches the
    live one. The scan is turned into world points at the step that took it, as live.
    """
    body = {int(pid): i for i, pid in enumerate(log.people_ids.tolist())}
    n = len(body)
    lx, ly, lz, lw = (float(v) for v in log.laser_orientation_xyzw)
    angles = log.scan_angles_rad + yaw_of(np.array([lw, lx, ly, lz]))  # beams in the base frame
    origin = np.asarray(log.laser_position_m[:2], dtype=float)
    hits = None
    for step in log.steps:
        xy, heading, visible = np.zeros((n, 2)), np.zeros(n), np.zeros(n, bool)
        try:
            idx = np.array([body[int(pid)] for pid in step.people_ids.tolist()], dtype=np.int64)
        except KeyError as e:
            raise ValueError(
                f"{log.path}: person {e.args[0]} at t = {step.t_s:.3f} s is not among the log's "
                "people bodies (metadata people_ids); the log is inconsistent"
            ) from None
        xy[idx], heading[idx], visible[idx] = step.people_xy, step.people_yaw_rad, True
        pos = np.asarray(step.position_m, dtype=float)
        if step.scan_is_new and step.scan_ranges_m is not None:
            hits = scan_hits_world(
                np.array([pos[0], pos[1], step.yaw_rad]), origin, angles, np.asarray(step.scan_ranges_m, dtype=float)
            )
        qx, qy, qz, qw = (float(v) for v in step.orientation_xyzw)
        yield Snapshot(
            t_s=step.t_s,
            base_pos=pos,
            base_quat=np.array([qw, qx, qy, qz]),
            velocity=np.asarray(step.velocity, dtype=float),
            people_xy=xy,
            people_heading_rad=heading,
            people_visible=visible,
            plan_world=step.plan,
            samples_world=step.samples_xy,
            predictions_world=step.predictions_xy,
            scan_hits_world=hits,
        )


def drawable(scenario: Scenario) -> tuple[Scenario, list[str]]:
    """A logged scenario as it can be drawn here, and what differs: a log names its visual meshes by
    their files, so where one is gone the video draws every mesh footprint's boxes instead."""
    missing = [(i, v.file) for i, v in enumerate(scenario.visuals) if not Path(v.file).is_file()]
    if not missing:
        return scenario, []
    obstacles = tuple(o.model_copy(update={"drawn": True}) if isinstance(o, Box) else o for o in scenario.obstacles)
    kept = tuple(v for v in scenario.visuals if Path(v.file).is_file())
    notes = [f"visuals.{i}: {file} is not here; the video draws the meshes' footprints instead" for i, file in missing]
    return scenario.model_copy(update={"obstacles": obstacles, "visuals": kept}), notes


def render_log(
    log: LogContents,
    path: Path,
    options: VideoOptions,
    progress: Callable[[float], None] | None = None,
    notice: Callable[[str], None] | None = None,
) -> int:
    """Re-render a logged episode into `path` without the planner or the dataset; returns the frame count.

    The world is rebuilt from the scenario stored in the log (`drawable`; `notice` gets a line for
    each visual mesh that is not here); poses and overlays come from the log. `progress` gets the
    simulation time (s) of each step rendered.
    """
    from twin import world as world_mod

    scenario, notes = drawable(log.scenario())
    for line in notes:
        if notice is not None:
            notice(line)
    world = world_mod.build(scenario, len(log.people_ids))
    renderer = SceneRenderer(world, scenario, options, log.people_ids)
    try:
        writer = VideoWriter(path, options.width, options.height, options.fps, options.crf, options.preset)
    except BaseException:
        renderer.close()
        raise
    video = Video(renderer, writer, f"{scenario.name} ({scenario.planner.name})")
    error: BaseException | None = None
    try:
        for snap in log_snapshots(log):
            video.push(snap)
            if progress is not None:
                progress(snap.t_s)
    except BaseException as e:
        error = e
        raise
    finally:
        _finish(video, None if error is None else type(error), error, None)
    return video.frames
