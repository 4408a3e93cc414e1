"""The scenario's static occupancy grid: its obstacles rasterised into `planner.api.OccupancyGrid`.

Built once per episode from the validated scenario (no MuJoCo: the obstacle shapes are the ones
`twin.world` compiles), and handed to the planner in every Observation, as a robot would get the
map of the building. People are not in it.

A cell is occupied when the obstacle, grown by half a cell, covers the cell centre: conservative
by at most half a cell, and thin walls never fall between cell centres. Walls are boxes along each
segment, extended by half a thickness at both ends as in `twin.world` (corners close). The grid
covers every obstacle, the start and the goal with `margin_m` to spare; beyond it is free.
"""

from __future__ import annotations

import math

import numpy as np

from planner.api import OccupancyGrid
from twin.scenario import Box, Cylinder, FieldError, Scenario, Wall, require_resolved

RESOLUTION_M = 0.05
MARGIN_M = 3.0
# 4 million cells (e.g. 100 m x 100 m at 0.05 m): the rasterisation's float temporaries stay near 200 MB;
# a typo such as a goal at (1000, 1000) would otherwise ask for gigabytes
MAX_CELLS = 4_000_000


def from_scenario(
    scenario: Scenario, resolution_m: float = RESOLUTION_M, margin_m: float = MARGIN_M
) -> OccupancyGrid | None:
    """The static map of `scenario`, or None when it has no obstacles (nothing to plan around)."""
    require_resolved(scenario, "the static map")
    if not scenario.obstacles:
        return None
    origin, cols, rows = _extent_of(scenario, resolution_m, margin_m)
    cx = origin[0] + (np.arange(cols) + 0.5) * resolution_m
    cy = origin[1] + (np.arange(rows) + 0.5) * resolution_m
    gx, gy = np.meshgrid(cx, cy)  # (rows, cols)
    occupied = np.zeros((rows, cols), dtype=bool)
    grow = 0.5 * resolution_m
    for o in scenario.obstacles:
        if isinstance(o, Box):
            occupied |= _box(gx, gy, o.center, (o.size[0] / 2 + grow, o.size[1] / 2 + grow), o.yaw_rad)
        elif isinstance(o, Cylinder):
            occupied |= np.hypot(gx - o.center[0], gy - o.center[1]) <= o.radius_m + grow
        else:
            for a, b in zip(o.points, o.points[1:]):
                half_len = math.dist(a, b) / 2 + o.thickness_m / 2
                centre = ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
                yaw = math.atan2(b[1] - a[1], b[0] - a[0])
                occupied |= _box(gx, gy, centre, (half_len + grow, o.thickness_m / 2 + grow), yaw)
    occupied.flags.writeable = False  # shared by every Observation of the episode
    origin.flags.writeable = False
    return OccupancyGrid(origin_xy=origin, resolution_m=resolution_m, occupied=occupied)


def check_size(
    scenario: Scenario, sources: list[tuple[str, ...]], resolution_m: float = RESOLUTION_M, margin_m: float = MARGIN_M
) -> None:
    """FieldError unless `scenario`'s static map fits in MAX_CELLS; obstacle i is named `sources[i]` (the
    field of the file it came from: a map's `obstacles.N`, or `scene`, for a scenario `twin.scenes`
    resolved)."""
    if scenario.obstacles:
        _extent_of(scenario, resolution_m, margin_m, sources)


def _extent_of(
    scenario: Scenario, resolution_m: float, margin_m: float, sources: list[tuple[str, ...]] | None = None
) -> tuple[np.ndarray, int, int]:
    """The grid's origin (2,), columns and rows over the start, the goal and every obstacle with
    `margin_m` to spare; FieldError naming the farthest field when it exceeds MAX_CELLS."""
    pts = [(scenario.robot.start.x, scenario.robot.start.y), (scenario.goal.x, scenario.goal.y)]
    fields = [("robot", "start"), ("goal",)]
    for i, o in enumerate(scenario.obstacles):
        corners = _extent(o)
        pts.extend(corners)
        fields.extend([sources[i] if sources is not None else ("obstacles", str(i))] * len(corners))
    xy = np.array(pts, dtype=float)
    origin = np.floor((xy.min(axis=0) - margin_m) / resolution_m) * resolution_m
    cols, rows = np.ceil((xy.max(axis=0) + margin_m - origin) / resolution_m).astype(int)
    if int(cols) * int(rows) > MAX_CELLS:
        # the field farthest from the others' median is the likely typo
        far = int(np.argmax(np.linalg.norm(xy - np.median(xy, axis=0), axis=1)))
        raise FieldError(
            fields[far],
            (
                f"the static map over robot.start, goal and the obstacles would span {cols * resolution_m:.0f} m x "
                f"{rows * resolution_m:.0f} m ({int(cols) * int(rows)} cells of {resolution_m:g} m, "
                f"at most {MAX_CELLS}); "
                f"{'.'.join(fields[far])} at ({xy[far, 0]:g}, {xy[far, 1]:g}) is far from the rest: keep the scene "
                f"within about {math.sqrt(MAX_CELLS) * resolution_m - 2 * margin_m:.0f} m"
            ),
        )
    return origin, int(cols), int(rows)


def _box(
    gx: np.ndarray, gy: np.ndarray, centre: tuple[float, float], half: tuple[float, float], yaw: float
) -> np.ndarray:
    """Cells whose centres lie in the box of half sizes `half` at `centre`, rotated by `yaw`."""
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = gx - centre[0], gy - centre[1]
    u = c * dx + s * dy
    v = -s * dx + c * dy
    return (np.abs(u) <= half[0]) & (np.abs(v) <= half[1])


def _extent(o: Box | Cylinder | Wall) -> list[tuple[float, float]]:
    """Points bounding an obstacle (for the grid's extent)."""
    if isinstance(o, Box):
        r = math.hypot(o.size[0], o.size[1]) / 2
    elif isinstance(o, Cylinder):
        r = o.radius_m
    else:
        return [
            (x + dx, y + dy)
            for x, y in o.points
            for dx, dy in ((o.thickness_m, o.thickness_m), (-o.thickness_m, -o.thickness_m))
        ]
    return [(o.center[0] - r, o.center[1] - r), (o.center[0] + r, o.center[1] + r)]
