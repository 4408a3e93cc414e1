"""Video overlays: visual-only geometry appended to a renderer's scene, and a text caption in the pixels.

The geometry is added to `mujoco.Renderer.scene` after `update_scene` and before `render`
(`mjv_initGeom` / `mjv_connector`), never to the model, so it cannot touch the simulation;
`update_scene` rewrites only the model's geoms, so the renderer (`twin.render.SceneRenderer`) keeps
what has not changed since the last frame and rewrites the rest. It plays the role of geom group 4
(`names.GROUP_OVERLAY`): the renderer draws it only while that group is enabled in its `MjvOption`.

The caption is drawn with Pillow (already installed as a dependency of imageio) into the top of
the frame, over a darkened band so it stays readable on any background.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

_EYE = np.eye(3).ravel()
_ZERO = np.zeros(3)
_LINE = int(mujoco.mjtGeom.mjGEOM_LINE)
_CAPSULE = int(mujoco.mjtGeom.mjGEOM_CAPSULE)
_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)
_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
_DECOR = int(mujoco.mjtCatBit.mjCAT_DECOR)
_UNKNOWN = int(mujoco.mjtObj.mjOBJ_UNKNOWN)

# Colours (RGBA, 0..1); heights (m) keep flat overlays just above the floor, in drawing order.
GOAL_RGBA = np.array([0.1, 0.75, 0.25, 0.45], np.float32)
GOAL_POLE_RGBA = np.array([0.1, 0.6, 0.2, 1.0], np.float32)
PLAN_RGBA = np.array([0.05, 0.8, 0.2, 1.0], np.float32)
SAMPLE_RGBA = np.array([0.25, 0.55, 1.0, 0.5], np.float32)
PREDICTION_RGBA = np.array([1.0, 0.5, 0.0, 0.95], np.float32)
SCAN_RGBA = np.array([0.95, 0.1, 0.1, 1.0], np.float32)
TRAIL_RGBA = np.array([0.6, 0.2, 0.8, 0.9], np.float32)
TRAIL_Z_M, SAMPLE_Z_M, PREDICTION_Z_M, PLAN_Z_M = 0.015, 0.025, 0.035, 0.045


class SceneOverlay:
    """Appends decoration geoms to one `MjvScene`; silently stops at `maxgeom` (counted in `dropped`).

    `line_scale` multiplies line widths (given in pixels at 480 rows), so lines look alike at any
    frame height.
    """

    def __init__(self, scene: mujoco.MjvScene, line_scale: float = 1.0) -> None:
        self.scene = scene
        self.line_scale = line_scale
        self.dropped = 0

    def _geom(self, kind: int, size: np.ndarray, pos: np.ndarray, rgba: np.ndarray) -> mujoco.MjvGeom | None:
        scn = self.scene
        if scn.ngeom >= scn.maxgeom:
            self.dropped += 1
            return None
        g = scn.geoms[scn.ngeom]
        mujoco.mjv_initGeom(g, kind, size, pos, _EYE, rgba)
        # mjv_initGeom leaves these to the caller (mjv_addGeoms sets them for model geoms)
        g.category, g.objtype, g.objid, g.segid = _DECOR, _UNKNOWN, -1, -1
        g.castshadow = 0
        scn.ngeom += 1
        return g

    def polyline(self, points: np.ndarray, rgba: np.ndarray, width_px: float) -> None:
        """A line through `points` (N, 3), N-1 segments of `width_px` pixels."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        width = width_px * self.line_scale
        for a, b in zip(pts[:-1], pts[1:]):
            g = self._geom(_LINE, _ZERO, _ZERO, rgba)
            if g is None:
                return
            mujoco.mjv_connector(g, _LINE, width, a, b)

    def tube(self, points: np.ndarray, rgba: np.ndarray, radius_m: float) -> None:
        """A chain of capsules through `points` (N, 3): seen with depth from any camera."""
        pts = np.ascontiguousarray(points, dtype=np.float64)
        for a, b in zip(pts[:-1], pts[1:]):
            if np.allclose(a, b):
                continue  # a zero-length connector has no direction
            g = self._geom(_CAPSULE, _ZERO, _ZERO, rgba)
            if g is None:
                return
            mujoco.mjv_connector(g, _CAPSULE, radius_m, a, b)

    def cubes(self, points: np.ndarray, rgba: np.ndarray, half_m: float) -> None:
        """A small axis-aligned cube at each point (M, 3): 12 triangles each, cheap in software GL."""
        size = np.full(3, half_m)
        for p in np.ascontiguousarray(points, dtype=np.float64):
            if self._geom(_BOX, size, p, rgba) is None:
                return

    def goal(self, xy: np.ndarray, tolerance_m: float) -> None:
        """The goal: a translucent disc of the goal tolerance and a pole with a ball, visible from afar."""
        x, y = float(xy[0]), float(xy[1])
        self._geom(_CYLINDER, np.array([tolerance_m, 0.004, 0.0]), np.array([x, y, 0.004]), GOAL_RGBA)
        self._geom(_CYLINDER, np.array([0.02, 0.6, 0.0]), np.array([x, y, 0.6]), GOAL_POLE_RGBA)
        self._geom(_SPHERE, np.array([0.07, 0.0, 0.0]), np.array([x, y, 1.22]), GOAL_POLE_RGBA)


def lift(xy: np.ndarray, z_m: float) -> np.ndarray:
    """(..., 2) ground points -> (..., 3) at height z_m."""
    xy = np.asarray(xy, dtype=np.float64)
    return np.concatenate([xy[..., :2], np.full(xy.shape[:-1] + (1,), z_m)], axis=-1)


def decimate(points: np.ndarray, max_points: int) -> np.ndarray:
    """At most `max_points` rows of `points`, evenly spaced, always keeping the first and the last."""
    n = len(points)
    if n <= max_points:
        return points
    keep = np.unique(np.round(np.linspace(0, n - 1, max_points)).astype(np.int64))
    return points[keep]


class Caption:
    """Text lines drawn into the top-left of RGB frames over a darkened band."""

    def __init__(self, height_px: int) -> None:
        self.size_px = max(10, int(round(height_px / 30)))
        self.font = ImageFont.load_default(size=self.size_px)
        self.pad_px = max(2, self.size_px // 4)

    def draw(self, frame: np.ndarray, lines: list[str]) -> None:
        """Draw `lines` into `frame` (H, W, 3) uint8, in place."""
        step = int(math.ceil(self.size_px * 1.25))
        band = min(frame.shape[0], self.pad_px * 2 + step * len(lines))
        strip = frame[:band]
        strip //= 3  # darken: readable white text whatever is behind it
        image = Image.fromarray(strip)
        draw = ImageDraw.Draw(image)
        for i, text in enumerate(lines):
            draw.text((self.pad_px * 2, self.pad_px + i * step), text, font=self.font, fill=(255, 255, 255))
        strip[:] = np.asarray(image)
