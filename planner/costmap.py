"""The reward map f_c (the paper's phi1): a local costmap from the lidar scan and the static map.

Each planning step, a square window centred on the robot (world-aligned, cells of `resolution_m`,
origin snapped to the cell grid so that cells do not jitter between steps) is filled with
obstacles: the static occupancy grid resampled into it, plus the current lidar returns, minus the
returns from the people the planner tracks (the paper's real-robot variant: people are dynamic
obstacles handled by the collision reward, not static ones; otherwise they would count twice, once
where they are now and once where they are predicted to be). Then, Nav2-style inflation by the
robot's footprint: with d the distance from a cell centre to the nearest obstacle cell centre,

    cost(d) = lethal_cost                                            if d <= r_lethal
            = inflation_cost * exp(-decay_per_m * (d - r_lethal))    if d <= r_lethal + inflation_m
            = 0                                                      otherwise,

where r_lethal = robot radius + safety_margin_m: a robot centre in a lethal cell touches an
obstacle. The distances come from an exact Euclidean distance transform bounded to the inflation
reach (`distance_transform`, compiled in `planner.costmap_kernel`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from planner.api import OccupancyGrid
from planner.settings import CostmapParams


def distance_transform(occupied: np.ndarray, max_cells: int) -> np.ndarray:
    """Euclidean distance (in cells) from each cell centre to the nearest occupied cell centre.

    Args:
        occupied: (rows, cols) bool.
        max_cells: distances up to this many cells are exact; farther cells get +inf.

    Returns:
        (rows, cols) float32.
    """
    return np.sqrt(squared_distance_transform(occupied, max_cells))


def squared_distance_transform(occupied: np.ndarray, max_cells: int) -> np.ndarray:
    """Squared `distance_transform` (float32 holding exact integers; +inf beyond `max_cells`).

    Exact for every distance <= max_cells (integer arithmetic throughout):
    `planner.costmap_kernel.squared_distance`, compiled, imported on the first call so that the
    planners that never build a map do not load numba.
    """
    from planner.costmap_kernel import squared_distance

    occupied = np.ascontiguousarray(occupied, dtype=bool)
    if occupied.ndim != 2:
        raise ValueError(f"occupied must be a 2-D grid, got shape {occupied.shape}")
    out = np.empty(occupied.shape, dtype=np.float32)
    # no distance within the grid exceeds rows + cols: a larger bound changes nothing (and its
    # square would overflow the kernel's integers)
    squared_distance(occupied, min(max(int(max_cells), 0), sum(occupied.shape)), out)
    return out


@dataclass(frozen=True)
class LocalCostmap:
    """A world-aligned cost grid around the robot: `cost[r, c]` covers the cell whose lower-left
    corner is origin + (c, r) * resolution (row = y, column = x, as `OccupancyGrid`)."""

    origin_xy: tuple[float, float]
    resolution_m: float
    cost: torch.Tensor  # (rows, cols) float32, per plan step
    squared_cells: (
        np.ndarray
    )  # (rows, cols) float32 squared distance to the nearest obstacle, in cells (+inf: beyond reach)

    @property
    def distance_m(self) -> np.ndarray:
        """(rows, cols) distance from each cell centre to the nearest obstacle cell centre, metres."""
        return np.sqrt(self.squared_cells) * np.float32(self.resolution_m)

    def lookup(self, xy: torch.Tensor) -> torch.Tensor:
        """Cost at float32 world points (..., >=2) (nearest cell); 0 outside the window.

        The outermost ring of cells is kept at cost 0 (`CostmapBuilder`), so points outside are
        clamped onto it instead of being masked. The window covers every point a plan can reach
        with room to spare, so the ring never holds a cost that matters. Float32 arithmetic as
        torch's: cell = floor((x - origin) * (1 / resolution)) (`costmap_kernel.lookup`).
        """
        from planner.costmap_kernel import lookup

        _check_points("lookup: xy", xy, xy.ndim - 1)
        flat = np.ascontiguousarray(xy.detach()[..., :2].reshape(-1, 2).numpy())
        out = np.empty(len(flat), dtype=np.float32)
        lookup(flat, *self._frame(), self.cost.numpy(), out)
        return torch.from_numpy(out).view(xy.shape[:-1])

    def along(self, start: torch.Tensor, states: torch.Tensor, fractions: np.ndarray) -> torch.Tensor:
        """(K, T * S) the cost at the S points `fractions` (S,) of the way along each step's chord
        (`torch.lerp` of the previous position, `start` (>=2,) for step 0, and float32 states
        (K, T, >=2)), each step's points in order: `lookup` of those points (`costmap_kernel.along`)."""
        from planner.costmap_kernel import along

        _check_points("along: states", states, 2)
        if start.numel() < 2:
            raise ValueError(f"along: start must hold x and y, got shape {tuple(start.shape)}")
        k, t_len = states.shape[:2]
        fractions = np.asarray(fractions, dtype=np.float32)
        out = np.empty((k, t_len * len(fractions)), dtype=np.float32)
        x0, y0 = (np.float32(v) for v in start.reshape(-1)[:2].tolist())
        s = np.ascontiguousarray(states.detach().numpy())
        along(x0, y0, s, fractions, *self._frame(), self.cost.numpy(), out)
        return torch.from_numpy(out)

    def _frame(self) -> tuple[np.float32, np.float32, np.float32]:
        """The origin and the inverse resolution as the cell arithmetic takes them (float32)."""
        return np.float32(self.origin_xy[0]), np.float32(self.origin_xy[1]), np.float32(1.0 / self.resolution_m)


def _check_points(what: str, xy: torch.Tensor, batch_dims: int) -> None:
    """The kernels read x and y without bounds checks, in float32: anything else is refused here."""
    if xy.dtype != torch.float32:
        raise TypeError(f"{what} must be float32 (the planners' dtype), got {xy.dtype}")
    if xy.ndim < 1 or xy.ndim != batch_dims + 1 or xy.shape[-1] < 2:
        raise ValueError(f"{what} must have shape ({', '.join(['N'] * batch_dims)}, >=2) (x, y), got {tuple(xy.shape)}")


class CostmapBuilder:
    """Builds a `LocalCostmap` each planning step; sizes and the cost profile are fixed at construction.

    Args:
        params: the cost profile and resolution.
        robot_radius_m: the robot's footprint radius (the lethal distance adds the safety margin).
        reach_m: the farthest a plan can get from the robot (v_max * horizon); the window's half
            size is reach + lethal + inflation + window margin.
    """

    def __init__(self, params: CostmapParams, robot_radius_m: float, reach_m: float) -> None:
        self.params = params
        self.robot_radius_m = float(robot_radius_m)
        self.lethal_m = self.robot_radius_m + params.safety_margin_m
        res = params.resolution_m
        self.max_cells = int(math.ceil((self.lethal_m + params.inflation_m) / res)) + 1
        half = reach_m + self.lethal_m + params.inflation_m + params.window_margin_m
        self.cells = int(math.ceil(2.0 * half / res))
        self.half_m = 0.5 * self.cells * res
        # cost as a function of the distance in cells, tabulated over the squared distances that can
        # occur (integers 0..max^2): the per-step map is then one table lookup
        d_m = np.sqrt(np.arange(self.max_cells**2 + 1, dtype=np.float64)) * res
        self._table = np.append(profile(d_m, self.lethal_m, params), 0.0).astype(np.float32)

    def build(self, pose_xy: np.ndarray, points_world: np.ndarray, static_map: OccupancyGrid | None) -> LocalCostmap:
        """The costmap around `pose_xy` (2,) from obstacle points (M, 2) and the static map.

        Callers remove people's returns from the points first (`remove_near`).
        """
        res = self.params.resolution_m
        n = self.cells
        origin = np.floor((np.asarray(pose_xy, dtype=float) - self.half_m) / res) * res
        occupied = np.zeros((n, n), dtype=bool)
        if static_map is not None:
            occupied |= resample(static_map, origin, res, n)
        if len(points_world):
            cr = np.floor((points_world - origin) / res).astype(np.int64)
            keep = (cr[:, 0] >= 0) & (cr[:, 0] < n) & (cr[:, 1] >= 0) & (cr[:, 1] < n)
            occupied[cr[keep, 1], cr[keep, 0]] = True
        from planner.costmap_kernel import costs

        d2 = squared_distance_transform(occupied, self.max_cells)
        # the table has one entry past max^2 for "beyond reach" (cost 0); the outermost ring is 0,
        # the ring `lookup` clamps onto
        cost = np.empty((n, n), dtype=np.float32)
        costs(d2, self._table, cost)
        return LocalCostmap((float(origin[0]), float(origin[1])), res, torch.from_numpy(cost), d2)


def profile(distance_m: np.ndarray, lethal_m: float, params: CostmapParams) -> np.ndarray:
    """The inflation profile cost(d) of the module docstring, for distances (...,) in metres."""
    d = np.asarray(distance_m, dtype=float)
    band = params.inflation_cost * np.exp(-params.decay_per_m * (d - lethal_m))
    return np.where(d <= lethal_m, params.lethal_cost, np.where(d <= lethal_m + params.inflation_m, band, 0.0))


def resample(grid: OccupancyGrid, origin_xy: np.ndarray, resolution_m: float, cells: int) -> np.ndarray:
    """The occupancy of a (cells, cells) window at `origin_xy` with `resolution_m`, by nearest cell.

    Both grids are world-aligned, so the row and column look-ups are separable (two 1-D index
    vectors instead of cells^2 points). Outside the static grid is free.
    """
    occ = np.asarray(grid.occupied, dtype=bool)
    centres = (np.arange(cells) + 0.5) * resolution_m
    cols = np.floor((origin_xy[0] + centres - grid.origin_xy[0]) / grid.resolution_m).astype(np.int64)
    rows = np.floor((origin_xy[1] + centres - grid.origin_xy[1]) / grid.resolution_m).astype(np.int64)
    col_ok = (cols >= 0) & (cols < occ.shape[1])
    row_ok = (rows >= 0) & (rows < occ.shape[0])
    out = occ[np.ix_(np.clip(rows, 0, occ.shape[0] - 1), np.clip(cols, 0, occ.shape[1] - 1))]
    return out & row_ok[:, None] & col_ok[None, :]


def remove_near(points: np.ndarray, centres: np.ndarray, radius_m: float) -> np.ndarray:
    """Points (M, 2) farther than `radius_m` from every centre (H, 2), compared in float64
    (`costmap_kernel.far_from`)."""
    if len(points) == 0 or len(centres) == 0:
        return points
    from planner.costmap_kernel import far_from

    pts = np.ascontiguousarray(points, dtype=np.float64)
    ctr = np.ascontiguousarray(centres, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2 or ctr.ndim != 2 or ctr.shape[1] != 2:
        raise ValueError(f"remove_near: points and centres must be (M, 2) and (H, 2), got {pts.shape} and {ctr.shape}")
    keep = np.empty(len(pts), dtype=bool)
    far_from(pts, ctr, float(radius_m) * float(radius_m), keep)
    return points[keep]


def scan_points_world(obs_pose: np.ndarray, points_robot: np.ndarray) -> np.ndarray:
    """Robot-frame points (M, 2) in the world frame, given the robot pose (3,)."""
    x, y, yaw = (float(v) for v in obs_pose)
    c, s = math.cos(yaw), math.sin(yaw)
    px, py = points_robot[:, 0], points_robot[:, 1]
    return np.stack([x + c * px - s * py, y + s * px + c * py], axis=-1)
