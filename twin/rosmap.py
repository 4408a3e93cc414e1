"""Occupancy maps in the ROS `map_server` format (Nav2's): read them as obstacles, write a scenario's.

A map is a YAML file beside an image (PGM or PNG):

    image: office.pgm          # relative to the YAML file
    resolution: 0.05           # metres per pixel
    origin: [-10.0, -5.0, 0.0] # the lower-left pixel's pose in the world: x, y, yaw
    negate: 0
    occupied_thresh: 0.65
    free_thresh: 0.25

and is read as map_server's "trinary" mode reads it: a pixel's occupancy is p = (255 - v) / 255 for
grey value v (p = v / 255 with `negate: 1`; colour images averaged over their channels; alpha is
dropped, where map_server would average it in: save maps without it; 8 bits per channel, as
map_saver writes them); above `occupied_thresh` it is occupied, below `free_thresh` free, else unknown
(missing thresholds default to map_saver's 0.65 and 0.25, which map_server itself requires). Image row 0
is the map's top (the largest y). Only occupied cells become obstacles; unknown ones are free space
for the physics, as a robot would find them.

`boxes` merges the occupied cells into few axis-aligned boxes (in the map's frame, then turned by
the origin's yaw): runs of cells along each row, and runs of rows with the same run stacked into one
box. A scenario obstacle `{type: map, file, height_m}` becomes those boxes (`twin.scenes.resolve`),
each 1 micrometre short of its cells on every side, so that the static map's rasteriser (a cell is
occupied when the obstacle grown by half a cell covers its centre) gives back exactly the map's
cells where they lie on its grid (0.05 m cells, origin on that grid, no yaw): a `twin map export`
imported again gives back every cell.

`write` is the other way: a scenario's static map (`twin.staticmap`) as map.yaml + map.pgm, occupied
0 (black), free 254, with map_saver's thresholds, both files written atomically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, UnidentifiedImageError

from planner.api import OccupancyGrid
from twin import yamlsrc
from twin.outputs import write_bytes, write_yaml

SHRINK_M = 1e-6  # boxes stop this short of their cells' edges (see the module docstring)
MIN_RESOLUTION_M = 1e-3  # well above 2 * SHRINK_M, and far finer than any floor plan
MAX_BOXES = 20_000  # each is a MuJoCo geom the lidar's rays test
MAX_PIXELS = 16_000_000  # 200 m x 200 m at 0.05 m; the static map holds at most 4 million cells anyway
OCCUPIED_THRESH, FREE_THRESH = 0.65, 0.25  # map_saver's (map_server requires both in the file)
OCCUPIED_VALUE, FREE_VALUE = 0, 254  # map_saver's grey values


class MapError(ValueError):
    """A map file that cannot be read: `file:line:column: field: message` where a field is at fault."""


@dataclass(frozen=True)
class RosMap:
    """A map as read: occupied cells (rows along +y from the origin, as `OccupancyGrid`), the
    lower-left corner's pose."""

    occupied: np.ndarray  # (rows, cols) bool, row 0 the bottom (the image's last row)
    resolution_m: float
    origin_xy: tuple[float, float]
    origin_yaw_rad: float


def _field_error(doc: yamlsrc.Located, field: str, message: str) -> MapError:
    line, col = doc.where((field,))
    return MapError(f"{doc.path}:{line}:{col}: {field}: {message}")


def read(path: Path) -> RosMap:
    """Read a map_server YAML and its image; MapError naming the file, line and field when it is bad."""
    path = Path(path)
    if not path.is_file():
        raise MapError(f"{path}: map file not found")
    try:
        doc = yamlsrc.load(path)
    except yamlsrc.YamlError as e:
        raise MapError(str(e)) from None
    value = doc.value
    if not isinstance(value, dict):
        raise MapError(f"{path}: a map file is a mapping with image, resolution and origin")
    for key in ("image", "resolution", "origin"):
        if key not in value:
            raise MapError(f"{path}: {key}: missing (map_server needs image, resolution and origin)")
    known = {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"}
    for key in value:
        if key not in known:
            raise _field_error(doc, key, f"unknown field (known: {', '.join(sorted(known))})")

    def number(key: str, default: float | None = None) -> float:
        v = value.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise _field_error(doc, key, f"{v!r} is not a finite number")
        return float(v)

    resolution = number("resolution")
    if resolution < MIN_RESOLUTION_M:
        raise _field_error(
            doc, "resolution", f"{resolution:g} must be at least {MIN_RESOLUTION_M:g} (metres per pixel)"
        )
    origin = value["origin"]
    if not (isinstance(origin, tuple) and len(origin) == 3 and all(isinstance(v, (int, float)) for v in origin)):
        raise _field_error(doc, "origin", f"{origin!r} must be [x, y, yaw]")
    occupied_thresh, free_thresh = number("occupied_thresh", OCCUPIED_THRESH), number("free_thresh", FREE_THRESH)
    if not 0 <= free_thresh <= occupied_thresh <= 1:
        raise _field_error(doc, "free_thresh", "need 0 <= free_thresh <= occupied_thresh <= 1")
    negate = value.get("negate", 0)
    if negate not in (0, 1):  # map_server takes 0/1 and true/false
        raise _field_error(doc, "negate", f"{negate!r} must be 0 or 1 (or false / true)")
    mode = value.get("mode", "trinary")
    if mode != "trinary":
        raise _field_error(doc, "mode", f"{mode!r}: only map_server's default, trinary, is read")
    if not isinstance(value["image"], str):
        raise _field_error(doc, "image", f"{value['image']!r} is not a file name")
    image = (path.parent / value["image"]).resolve()
    try:
        with Image.open(image) as im:
            # the size is in the header: refuse a map too large before decoding it
            if im.width * im.height > MAX_PIXELS:
                raise _field_error(
                    doc,
                    "image",
                    f"{image} is {im.width} x {im.height} pixels, more than {MAX_PIXELS} (use a coarser map)",
                )
            if im.mode not in ("1", "L", "LA", "P", "RGB", "RGBA"):
                raise _field_error(doc, "image", f"{image} has pixel mode {im.mode}; save it with 8 bits per channel")
            pixels = np.asarray(im.convert("RGB"), dtype=np.uint16)  # alpha dropped (see the module docstring)
    except FileNotFoundError:
        raise _field_error(doc, "image", f"{image} not found") from None
    except (UnidentifiedImageError, OSError, Image.DecompressionBombError) as e:
        raise _field_error(doc, "image", f"{image} is not an image PIL can read ({e})") from None
    grey = pixels.sum(axis=-1) / 3.0
    p = grey / 255.0 if negate else (255.0 - grey) / 255.0
    occupied = (p > occupied_thresh)[::-1]  # image row 0 is the top; rows run along +y here
    return RosMap(np.ascontiguousarray(occupied), resolution, (float(origin[0]), float(origin[1])), float(origin[2]))


def boxes(rmap: RosMap) -> list[tuple[tuple[float, float], tuple[float, float], float]]:
    """The occupied cells as few boxes: (centre (x, y) world, size (x, y), yaw) each, yaw the origin's.

    Greedy: each row's runs of occupied cells, and a run continued upward while the next row has the
    same run, one box per stack."""
    occ = rmap.occupied
    rows, cols = occ.shape
    res = rmap.resolution_m
    open_runs: dict[tuple[int, int], int] = {}  # (first col, end col) -> first row of the stack
    rects: list[tuple[int, int, int, int]] = []  # row0, row1 (exclusive), col0, col1 (exclusive)
    for r in range(rows + 1):
        runs = set()
        if r < rows:
            line = np.concatenate([[False], occ[r], [False]]).astype(np.int8)
            edges = np.flatnonzero(np.diff(line))
            runs = {(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])}
        for run in list(open_runs):
            if run not in runs:
                rects.append((open_runs.pop(run), r, *run))
        for run in runs:
            open_runs.setdefault(run, r)
    if len(rects) > MAX_BOXES:
        raise MapError(
            f"the occupied cells make {len(rects)} boxes, more than {MAX_BOXES}; use coarser cells (a map's "
            "resolution, a mesh's cell_m): each box is a geom every lidar ray is tested against"
        )
    c, s = math.cos(rmap.origin_yaw_rad), math.sin(rmap.origin_yaw_rad)
    ox, oy = rmap.origin_xy
    out = []
    for r0, r1, c0, c1 in sorted(rects):
        u, v = (c0 + c1) / 2 * res, (r0 + r1) / 2 * res  # centre in the map's frame
        size = ((c1 - c0) * res - 2 * SHRINK_M, (r1 - r0) * res - 2 * SHRINK_M)
        out.append(((ox + c * u - s * v, oy + s * u + c * v), size, rmap.origin_yaw_rad))
    return out


def write(path: Path, grid: OccupancyGrid) -> tuple[Path, Path]:
    """`grid` as map_server files: `path` (YAML) and the PGM beside it with the same stem."""
    path = Path(path)
    image = path.with_suffix(".pgm")
    occupied = np.asarray(grid.occupied, dtype=bool)[::-1]  # the image's row 0 is the map's top
    pixels = np.where(occupied, OCCUPIED_VALUE, FREE_VALUE).astype(np.uint8)
    rows, cols = pixels.shape
    pgm = f"P5\n{cols} {rows}\n255\n".encode() + pixels.tobytes()
    write_bytes(image, pgm)
    ox, oy = (float(v) for v in grid.origin_xy)
    write_yaml(
        path,
        {
            "image": image.name,
            "mode": "trinary",
            "resolution": float(grid.resolution_m),
            "origin": [ox, oy, 0.0],
            "negate": 0,
            "occupied_thresh": OCCUPIED_THRESH,
            "free_thresh": FREE_THRESH,
        },
    )
    return path, image
