"""Mesh obstacles (`{type: mesh}`): a mesh file's footprint as boxes, through trimesh.

MuJoCo collides a mesh as its convex hull, which would fill a room or a U-shaped building in. So the
mesh is cut by horizontal planes (`trimesh.intersections.mesh_plane`) at `slice_heights_m` above its
lowest point, each section is filled on a grid of `cell_m` cells (even-odd scanlines across the
section's segments, plus every cell a segment crosses, so an open surface such as a lone wall quad
still blocks), the sections are united, and the occupied cells become boxes from the floor to the
mesh's top (`twin.rosmap.boxes`, the rectangle decomposition the maps use). What the footprint does
not hold: overhangs (a table's top is solid to the floor where the table stands) and floors above
the highest slice. Those boxes are felt, not drawn: videos show the mesh itself (`load`'s vertices as
a visual geom, `twin.world`), which nothing collides with or scans.

Errors name the file: a missing or unreadable mesh, one with no faces, a footprint with nothing in
it (every slice above the mesh, or a mesh too small for the cells).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from twin.rosmap import RosMap, boxes

MAX_CELLS = 16_000_000  # 200 m x 200 m at 0.05 m, as a map's pixels


class MeshError(ValueError):
    """A mesh file that cannot become obstacles; the message names the file."""


def load(path: Path, scale: float, x: float, y: float, yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """The mesh's vertices (V, 3) in the world (scaled about its origin, yawed, moved) and faces (F, 3)."""
    import trimesh  # a dependency; imported here so a scenario without meshes never loads it

    if not path.is_file():
        raise MeshError(f"{path}: no such mesh file")
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many kinds for unreadable files
        raise MeshError(f"{path}: not a mesh trimesh can read (STL, OBJ, PLY, ...): {e}") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise MeshError(f"{path}: the file holds no triangles")
    v = np.asarray(mesh.vertices, dtype=np.float64) * scale
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    world = np.column_stack([c * v[:, 0] - s * v[:, 1] + x, s * v[:, 0] + c * v[:, 1] + y, v[:, 2]])
    if not np.all(np.isfinite(world)):
        raise MeshError(f"{path}: vertices that are not finite numbers")
    return world, np.asarray(mesh.faces, dtype=np.int64)


def footprint(
    path: Path, vertices: np.ndarray, faces: np.ndarray, slice_heights_m: tuple[float, ...], cell_m: float
) -> RosMap:
    """The union of the mesh's sections at `slice_heights_m` above its lowest point, as occupied cells."""
    import trimesh

    mesh = trimesh.Trimesh(vertices=vertices, faces=faces, process=False)
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    origin = (math.floor(lo[0] / cell_m) * cell_m - cell_m, math.floor(lo[1] / cell_m) * cell_m - cell_m)
    cols = int(math.ceil((hi[0] - origin[0]) / cell_m)) + 2
    rows = int(math.ceil((hi[1] - origin[1]) / cell_m)) + 2
    if rows * cols > MAX_CELLS:
        raise MeshError(f"{path}: its footprint is {rows} x {cols} cells of {cell_m} m, more than {MAX_CELLS}")
    occupied = np.zeros((rows, cols), bool)
    for h in slice_heights_m:
        z = lo[2] + h
        if z >= hi[2]:
            continue
        lines = trimesh.intersections.mesh_plane(mesh, plane_normal=[0, 0, 1], plane_origin=[0, 0, z])
        if len(lines):
            occupied |= _fill(lines[:, :, :2], origin, cell_m, occupied.shape)
    if not occupied.any():
        raise MeshError(
            f"{path}: no section at slice heights {list(slice_heights_m)} m above its lowest point "
            f"(it spans {hi[2] - lo[2]:.3g} m) covers a cell of {cell_m} m"
        )
    return RosMap(occupied, cell_m, origin, 0.0)


def _fill(segments: np.ndarray, origin: tuple[float, float], cell: float, shape: tuple[int, int]) -> np.ndarray:
    """Cells inside the closed curves the segments (N, 2, 2) form (even-odd rule at each cell row's
    centre line), and every cell a segment passes through."""
    rows, cols = shape
    out = np.zeros(shape, bool)
    a, b = segments[:, 0], segments[:, 1]
    centres_y = origin[1] + (np.arange(rows) + 0.5) * cell
    for r, yc in enumerate(centres_y):
        # half-open in y, so a vertex on the line is counted once
        cross = (a[:, 1] <= yc) != (b[:, 1] <= yc)
        if not cross.any():
            continue
        t = (yc - a[cross, 1]) / (b[cross, 1] - a[cross, 1])
        xs = np.sort(a[cross, 0] + t * (b[cross, 0] - a[cross, 0]))
        centres_x = origin[0] + (np.arange(cols) + 0.5) * cell
        inside = (np.searchsorted(xs, centres_x) % 2) == 1
        out[r] |= inside
    # the segments themselves, sampled at a quarter cell
    length = np.linalg.norm(b - a, axis=1)
    n = np.maximum(1, np.ceil(length / (cell / 4)).astype(int))
    for seg_a, seg_b, k in zip(a, b, n):
        t = np.linspace(0.0, 1.0, k + 1)[:, None]
        pts = seg_a + t * (seg_b - seg_a)
        c = np.floor((pts[:, 0] - origin[0]) / cell).astype(int)
        r = np.floor((pts[:, 1] - origin[1]) / cell).astype(int)
        ok = (r >= 0) & (r < rows) & (c >= 0) & (c < cols)
        out[r[ok], c[ok]] = True
    return out


def obstacle_boxes(
    path: Path, scale: float, x: float, y: float, yaw_rad: float, slice_heights_m: tuple[float, ...], cell_m: float
) -> tuple[list[tuple[tuple[float, float], tuple[float, float], float]], float]:
    """The mesh's footprint as boxes ((centre, size, yaw) each, as `twin.rosmap.boxes`) and their
    height: from the floor to the mesh's top."""
    vertices, faces = load(path, scale, x, y, yaw_rad)
    top = float(vertices[:, 2].max())
    if top <= 0:
        raise MeshError(f"{path}: the mesh lies below the floor (its top at {top:.3g} m)")
    return boxes(footprint(path, vertices, faces, slice_heights_m, cell_m)), top
