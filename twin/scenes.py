"""The static obstacles of the ETH/UCY recordings, registered into each benchmark file's own frame.

The benchmark files (`eth/test/biwi_eth.txt`, ...) drop the walls, the tram stop's shelter and poles,
the shop fronts and the parked car that the recorded people walk around. They come back here from the
OpenTraj copies of the originals (`originals/`, see the data's SOURCE.md), read at run time (nothing
of the data is in this repository):

| scene | recording | obstacles, from | into the benchmark frame |
|---|---|---|---|
| eth | seq_eth | map.xml: the two side walls and the end wall with its doorway | the fitted obsmat transform |
| hotel | seq_hotel | map.xml: the shelter (closed outline) and three poles (circles) | the same |
| zara1 | zara01 | static.txt: the shop front's outline, pixels through H.txt; map.xml: the car | the same |
| zara2 | zara02 | map.xml: the shop front | the same |

Frames. The originals' world frame (`obsmat.txt`, in which map.xml is written and into which H.txt
maps pixels) is not always the benchmark file's: SOURCE.md warns that the UCY ones differ. The
transform is fitted from the data on every load: the same people's tracks in both files (ped ids
match), obsmat linearly interpolated at each benchmark sample's frame plus an offset (searched over
-10..10 frames: the zara obsmat samples sit one frame after the benchmark's), and a least-squares
affine map between them. For ETH and HOTEL it comes out the identity within 4 mm RMS, the rounding
of the benchmark's 2 decimals; for zara01 it is an affine map (the benchmark frame is the video's
pixels scaled per axis, the obsmat frame H.txt's, which has a skew), 0.1 mm RMS; zara02's obsmat is
in a frame of its own, 7.5 mm RMS. `Registration` carries the residuals.

Pixels. ETH's and UCY's H.txt take a pixel as (row, col); zara's static.txt lists (col, row).

Map.xml segments outside the recording (an end more than `EXTENT_MARGIN_M` beyond the tracks'
bounding box) are dropped: zara01's map.xml also holds zara02's shop front, which lands off its image.

Every obstacle is a wall `WALL_THICKNESS_M` thick (ETH's map draws its walls about 0.22 m wide) or,
for the poles, a cylinder of map.xml's radius. tests/test_scenes.py checks that at most 0.5 % of each
recording's samples fall inside them (a misregistered map puts people inside walls).

map.png. map.xml is OpenTraj's drawing; the dataset authors' own obstacle map of ETH and HOTEL is
map.png (image pixels, through H.txt into the obsmat frame). `load` holds the rebuilt obstacles to it
both ways (`check_map_png`): every obstacle pixel lies within `PNG_AGREEMENT_M` of an obstacle (the
shipped copies: 0.15 m for ETH, whose drawn walls are wider than 0.2 m, 0.23 m for HOTEL, whose map
fills the shelter that is rebuilt as its outline), and every point of the obstacles' centre lines and
every pole centre within it of an obstacle pixel (0.03 m and 0.01 m); a copy that differs is an error.
The walls come from map.xml, not the pixels, as its straight segments make three walls where the
pixels' cells would make some sixty boxes.
"""

from __future__ import annotations

import functools
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from planner.tracks import DatasetError, TrackSet, read_tracks
from twin import meshes, rosmap, staticmap
from twin.people import dataset_to_world
from twin.scenario import (
    Box,
    Cylinder,
    DataDirError,
    FieldError,
    GoalOutOfReach,
    MapFile,
    MeshFile,
    Pose2D,
    Scenario,
    ScenarioError,
    VisualMesh,
    Wall,
    check_data_dir,
    goal_problems,
    locate,
    names_files,
)

WALL_THICKNESS_M = 0.2
WALL_HEIGHT_M = 1.0
EXTENT_MARGIN_M = 2.0
OFFSETS = range(-10, 11)  # obsmat frame - benchmark frame, searched
MAX_RMS_M = 0.02  # a fit worse than this is another copy of the data (the shipped ones: 0.1-7.5 mm)
PNG_AGREEMENT_M = 0.3  # map.png against the rebuilt obstacles, both ways (the shipped ones: at most 0.23 m)
PNG_OCCUPIED = 128  # map.png's obstacle pixels are white (255; ETH's has a few faint ones from resampling)


@dataclass(frozen=True)
class SceneSource:
    """Where one scene's obstacles and frames come from, relative to the data directory."""

    benchmark: str  # the benchmark file whose frame the obstacles are put in
    originals: str  # the OpenTraj folder: obsmat.txt, H.txt, map.xml, static.txt
    static_outline: bool  # static.txt (pixels) is an obstacle outline
    map_xml: bool  # map.xml's lines and circles are obstacles
    map_png: bool = False  # the dataset authors' map.png checks them (`check_map_png`)


SCENES: dict[str, SceneSource] = {
    "eth": SceneSource("eth/test/biwi_eth.txt", "originals/ETH/seq_eth", False, True, map_png=True),
    "hotel": SceneSource("hotel/test/biwi_hotel.txt", "originals/ETH/seq_hotel", False, True, map_png=True),
    "zara1": SceneSource("zara1/test/crowds_zara01.txt", "originals/UCY/zara01", True, True),
    # zara02's static.txt outline runs through people who stand at the shop window (UCY annotates heads);
    # its map.xml front lies 0.7 m further in and bounds them
    "zara2": SceneSource("zara2/test/crowds_zara02.txt", "originals/UCY/zara02", False, True),
}


def scene_of(benchmark_file: str) -> str:
    """The scene whose obstacles are in this benchmark file's frame (`SCENES`); ValueError for none."""
    for name, source in SCENES.items():
        if source.benchmark == benchmark_file:
            return name
    raise ValueError(
        f"{benchmark_file!r} has no rebuilt scene (the scenes' files: {[s.benchmark for s in SCENES.values()]})"
    )


@dataclass(frozen=True)
class Registration:
    """obsmat (originals' world frame) -> benchmark frame: x_b = A @ x_o + b, fitted on `samples` pairs."""

    matrix: np.ndarray  # (2, 2)
    offset: np.ndarray  # (2,)
    frame_offset: int  # obsmat frame = benchmark frame + this
    samples: int
    rms_m: float
    max_m: float

    def apply(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) originals' world -> (N, 2) benchmark frame."""
        return np.asarray(xy, dtype=float) @ self.matrix.T + self.offset


def _pairs(bench: TrackSet, obsmat: TrackSet, frame_offset: int) -> tuple[np.ndarray, np.ndarray]:
    """(obsmat, benchmark) positions of the same people at the same instants: each benchmark sample with
    the obsmat track interpolated at its frame + `frame_offset`, where that lies within the track."""
    by_id = {t.ped_id: t for t in obsmat.tracks}
    src, dst = [], []
    for track in bench.tracks:
        other = by_id.get(track.ped_id)
        if other is None or len(other.frames) < 2:
            continue
        f = track.frames + frame_offset
        within = (f >= other.frames[0]) & (f <= other.frames[-1])
        if not within.any():
            continue
        f = f[within]
        src.append(np.stack([np.interp(f, other.frames, other.xy[:, i]) for i in range(2)], axis=1))
        dst.append(track.xy[within])
    if not src:
        return np.zeros((0, 2)), np.zeros((0, 2))
    return np.concatenate(src), np.concatenate(dst)


def _fit(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least-squares affine dst ~ A src + b; returns A, b and the residual distances."""
    design = np.hstack([src, np.ones((len(src), 1))])
    solution, *_ = np.linalg.lstsq(design, dst, rcond=None)  # (3, 2)
    matrix, offset = solution[:2].T, solution[2]
    return matrix, offset, np.linalg.norm(src @ matrix.T + offset - dst, axis=1)


def register(bench: TrackSet, obsmat: TrackSet) -> Registration:
    """The affine map from obsmat's frame to the benchmark file's, at the frame offset that fits best."""
    best: Registration | None = None
    for frame_offset in OFFSETS:
        src, dst = _pairs(bench, obsmat, frame_offset)
        if len(src) < 10:
            continue
        matrix, offset, residual = _fit(src, dst)
        rms = float(np.sqrt(np.mean(residual**2)))
        if best is None or rms < best.rms_m:
            best = Registration(matrix, offset, frame_offset, len(src), rms, float(residual.max()))
    if best is None:
        raise ValueError(f"{bench.path} and {obsmat.path} share no people to register them by")
    if best.rms_m > MAX_RMS_M:
        raise ValueError(
            f"{obsmat.path} registers onto {bench.path} with {best.rms_m * 100:.1f} cm RMS at best, more than "
            f"{MAX_RMS_M * 100:g} cm: not the copy these obstacles were checked against (SOURCE.md lists it)"
        )
    return best


def _homography(path: Path) -> np.ndarray:
    return np.loadtxt(path).reshape(3, 3)


def pixels_to_world(homography: np.ndarray, row_col: np.ndarray) -> np.ndarray:
    """(N, 2) pixels as (row, col), ETH's and UCY's H.txt convention -> (N, 2) world metres."""
    p = np.hstack([np.asarray(row_col, dtype=float), np.ones((len(row_col), 1))]) @ homography.T
    return p[:, :2] / p[:, 2:3]


def _map_xml(path: Path) -> tuple[list[np.ndarray], list[tuple[float, float, float]]]:
    """map.xml's lines as (2, 2) segments and its circles as (x, y, r), in the originals' world frame."""
    root = ET.parse(path).getroot()
    lines = [
        np.array([[float(e.get("x1")), float(e.get("y1"))], [float(e.get("x2")), float(e.get("y2"))]])
        for e in root.iter()
        if e.tag.endswith("}Line") or e.tag == "Line"
    ]
    circles = [
        (float(e.get("x")), float(e.get("y")), float(e.get("radius")))
        for e in root.iter()
        if e.tag.endswith("}Circle") or e.tag == "Circle"
    ]
    return lines, circles


def _polylines(segments: list[np.ndarray]) -> list[np.ndarray]:
    """Chain segments that meet end to start (within 1 mm) into polylines (K, 2), in order."""
    chains: list[list[np.ndarray]] = []
    for seg in segments:
        if chains and np.linalg.norm(chains[-1][-1] - seg[0]) < 1e-3:
            chains[-1].append(seg[1])
        else:
            chains.append([seg[0], seg[1]])
    return [np.array(c) for c in chains]


@dataclass(frozen=True)
class SceneObstacles:
    """One scene's obstacles in its benchmark file's frame, and how they got there."""

    name: str
    obstacles: tuple[Wall | Cylinder, ...]
    registration: Registration
    extent: np.ndarray  # (2, 2) the recording's bounding box [[x_min, y_min], [x_max, y_max]]


@functools.cache
def load(name: str, data_dir: Path) -> SceneObstacles:
    """Scene `name`'s obstacles (walls and cylinders, in the benchmark frame), read from `data_dir`."""
    source = SCENES[name]
    folder = data_dir / source.originals
    bench = read_tracks(data_dir / source.benchmark)
    registration = register(bench, read_tracks(folder / "obsmat.txt", "obsmat"))
    xy = np.concatenate([t.xy for t in bench.tracks])
    extent = np.array([xy.min(axis=0), xy.max(axis=0)])

    def within(points: np.ndarray) -> bool:
        return bool(((points >= extent[0] - EXTENT_MARGIN_M) & (points <= extent[1] + EXTENT_MARGIN_M)).all())

    outlines: list[np.ndarray] = []
    circles: list[tuple[float, float, float]] = []
    if source.static_outline:
        col_row = np.loadtxt(folder / "static.txt", ndmin=2)
        world = pixels_to_world(_homography(folder / "H.txt"), col_row[:, ::-1])
        outlines.append(registration.apply(world))
    if source.map_xml:
        lines, round_ones = _map_xml(folder / "map.xml")
        segments = [registration.apply(s) for s in lines]
        outlines.extend(_polylines([s for s in segments if within(s)]))
        scale = float(np.sqrt(abs(np.linalg.det(registration.matrix))))  # the frames' mean scale (affine)
        for x, y, r in round_ones:
            centre = registration.apply(np.array([[x, y]]))[0]
            if within(centre[None]):
                circles.append((float(centre[0]), float(centre[1]), r * scale))
    obstacles: list[Wall | Cylinder] = [
        Wall(
            type="wall",
            points=tuple((round(float(x), 4), round(float(y), 4)) for x, y in line),
            thickness_m=WALL_THICKNESS_M,
            height_m=WALL_HEIGHT_M,
        )
        for line in outlines
    ]
    obstacles.extend(
        Cylinder(type="cylinder", center=(round(x, 4), round(y, 4)), radius_m=r, height_m=WALL_HEIGHT_M)
        for x, y, r in circles
    )
    if source.map_png:
        check_map_png(map_png_points(folder, registration), tuple(obstacles), folder / "map.png")
    for array in (registration.matrix, registration.offset, extent):
        array.flags.writeable = False  # cached: shared by every caller
    return SceneObstacles(name, tuple(obstacles), registration, extent)


def map_png_points(folder: Path, registration: Registration) -> np.ndarray:
    """(N, 2) the centres of map.png's obstacle pixels, through H.txt and `registration`, in the
    benchmark frame."""
    import imageio.v3 as iio

    rows, cols = np.nonzero(np.asarray(iio.imread(folder / "map.png")) >= PNG_OCCUPIED)
    return registration.apply(pixels_to_world(_homography(folder / "H.txt"), np.stack([rows, cols], axis=1)))


def map_png_gaps(pixels: np.ndarray, obstacles: tuple[Wall | Cylinder, ...]) -> tuple[float, float]:
    """(farthest obstacle pixel from the obstacles, farthest obstacle centre-line point from a pixel), m."""
    to_obstacles = np.full(len(pixels), np.inf)
    centre_lines = []
    for o in obstacles:
        if isinstance(o, Cylinder):
            c = np.array(o.center)
            to_obstacles = np.minimum(to_obstacles, np.linalg.norm(pixels - c, axis=1) - o.radius_m)
            centre_lines.append(c[None])
            continue
        points = np.array(o.points)
        for a, b in zip(points[:-1], points[1:]):
            ab = b - a
            t = np.clip((pixels - a) @ ab / (ab @ ab), 0.0, 1.0)
            gap = np.linalg.norm(pixels - (a + t[:, None] * ab), axis=1) - o.thickness_m / 2
            to_obstacles = np.minimum(to_obstacles, gap)
            centre_lines.append(a + np.linspace(0.0, 1.0, max(2, int(np.linalg.norm(ab) / 0.05)))[:, None] * ab)
    line = np.concatenate(centre_lines)
    to_pixels = np.sqrt(((line[:, None, :] - pixels[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
    return float(np.maximum(to_obstacles, 0.0).max()), float(to_pixels.max())


def check_map_png(pixels: np.ndarray, obstacles: tuple[Wall | Cylinder, ...], path: Path) -> None:
    """ValueError where map.png and the rebuilt obstacles part by more than PNG_AGREEMENT_M."""
    pixel_gap, line_gap = map_png_gaps(pixels, obstacles)
    if max(pixel_gap, line_gap) > PNG_AGREEMENT_M:
        raise ValueError(
            f"{path}: its obstacles and map.xml's part by {max(pixel_gap, line_gap):.2f} m (an obstacle pixel "
            f"{pixel_gap:.2f} m from the rebuilt obstacles, a rebuilt one {line_gap:.2f} m from the pixels), "
            f"more than {PNG_AGREEMENT_M} m: not the copy SOURCE.md lists"
        )


def _moved(o: Wall | Cylinder, pose: Pose2D) -> Wall | Cylinder:
    """`o` from the dataset frame into the world, moved as the people are (`people.dataset_to_world`)."""

    def move(points: tuple[tuple[float, float], ...]) -> tuple[tuple[float, float], ...]:
        world = dataset_to_world(np.array(points, dtype=float), np.array([pose.x, pose.y]), pose.yaw_rad)
        return tuple((float(x), float(y)) for x, y in world)

    if isinstance(o, Cylinder):
        return o.model_copy(update={"center": move((o.center,))[0]})
    return o.model_copy(update={"points": move(o.points)})


def resolve(scenario: Scenario, scenario_path: Path, data_dir: Path | None) -> Scenario:
    """The scenario with the obstacles that files describe among its own, ready to build: each
    `{type: map}` entry replaced by its occupied cells as boxes (`twin.rosmap`, the file relative to
    the scenario), and the `scene`'s obstacles (moved by people.offset) appended with `scene`
    cleared, so that the result (what the episode, its log and its video use) stands on its own.
    Checked against the file as its own obstacles are, with errors at the field they came from: the
    goal against the new obstacles, the static map's size (ScenarioError, as is a bad map file); a
    missing data directory or original is a DataDirError."""
    if not names_files(scenario):
        return scenario
    obstacles: list[Any] = []
    sources: list[tuple[str, ...]] = []  # the file's field each resolved obstacle comes from
    problems: list[str] = []  # the goal against what each file adds
    visuals = [_visual(v, scenario_path, i) for i, v in enumerate(scenario.visuals)]
    where = f"{locate(scenario_path, ('goal',))}: goal"
    for i, o in enumerate(scenario.obstacles):
        if not isinstance(o, MapFile | MeshFile):
            obstacles.append(o)
            sources.append(("obstacles", str(i)))
            continue
        path = (scenario_path.parent / o.file).resolve()
        try:
            if isinstance(o, MapFile):
                cells, height, kind = rosmap.boxes(rosmap.read(path)), o.height_m, "map"
            else:
                p = o.pose
                cells, height = meshes.obstacle_boxes(path, o.scale, p.x, p.y, p.yaw_rad, o.slice_heights_m, o.cell_m)
                kind = "mesh"
        except (rosmap.MapError, meshes.MeshError) as e:
            raise ScenarioError(
                [f"{locate(scenario_path, ('obstacles', i, 'file'))}: obstacles.{i}.file: {e}"]
            ) from None
        # a mesh is drawn as itself; its footprint's boxes are for the physics, the lidar and the map
        drawn = kind == "map"
        if kind == "mesh":
            visuals.append(VisualMesh(file=str(path), scale=o.scale, pose=o.pose))
        boxes = tuple(
            Box(type="box", center=c, size=size, yaw_rad=yaw, height_m=height, drawn=drawn) for c, size, yaw in cells
        )
        obstacles.extend(boxes)
        sources.extend([("obstacles", str(i))] * len(boxes))
        problems += [f"{where}: {p}" for p in goal_problems(scenario, boxes, f"obstacles.{i} ({kind} {o.file}), box")]
    if scenario.scene is not None:
        added = _scene_obstacles(scenario, scenario_path, data_dir)
        obstacles.extend(added)
        sources.extend([("scene",)] * len(added))
        problems += [f"{where}: {p}" for p in goal_problems(scenario, added, f"scene {scenario.scene}")]
    if problems:
        raise GoalOutOfReach(problems)
    resolved = scenario.model_copy(update={"obstacles": tuple(obstacles), "scene": None, "visuals": tuple(visuals)})
    try:
        staticmap.check_size(resolved, sources)
    except FieldError as e:
        raise ScenarioError([f"{locate(scenario_path, e.field)}: {e}"]) from None
    return resolved


def _visual(v: VisualMesh, scenario_path: Path, i: int) -> VisualMesh:
    """`visuals.i` with its file absolute, checked readable (ScenarioError at `visuals.i.file`)."""
    path = (scenario_path.parent / v.file).resolve()
    try:
        meshes.load(path, v.scale, v.pose.x, v.pose.y, v.pose.yaw_rad)
    except meshes.MeshError as e:
        raise ScenarioError([f"{locate(scenario_path, ('visuals', i, 'file'))}: visuals.{i}.file: {e}"]) from None
    return v.model_copy(update={"file": str(path)})


def _scene_obstacles(scenario: Scenario, scenario_path: Path, data_dir: Path | None) -> tuple[Wall | Cylinder, ...]:
    """The scenario's `scene` obstacles in the world (people.offset applied), read from `data_dir`."""
    name = scenario.scene
    at = f"{locate(scenario_path, ('scene',))}: scene {name!r}"
    people = scenario.people
    if people is not None and people.dataset is not None:
        # the obstacles are in the frame of the scene's benchmark recording: other people would walk elsewhere
        stem = Path(SCENES[name].benchmark).stem
        files = (people.dataset,) if isinstance(people.dataset, str) else people.dataset
        if people.format != "eth_ucy" or any(not Path(f).stem.startswith(stem) for f in files):
            raise ScenarioError(
                [
                    f"{at}: its obstacles are in the frame of {stem}.txt (eth_ucy format, its train/val cuts "
                    f"too), but people.dataset is {people.dataset!r} ({people.format}); replay that recording"
                ]
            )
    if data_dir is None:
        raise DataDirError(
            f"{at} needs the ETH/UCY data directory (its originals/); pass --data-dir DIR or set TWIN_DATA=DIR"
        )
    check_data_dir(data_dir)
    missing = [f for f in _needed(SCENES[name]) if not (data_dir / f).is_file()]
    if missing:
        raise DataDirError(
            f"{at} needs {', '.join(missing)} under {data_dir} (OpenTraj's originals, as the data's SOURCE.md "
            "lists them; `twin data fetch` brings the benchmark files only)"
        )
    try:
        loaded = load(name, data_dir.resolve())
    except (DatasetError, ValueError, ET.ParseError, TypeError) as e:
        raise DataDirError(f"{at}: {e}") from None
    offset = people.offset if people is not None else Pose2D()
    return tuple(_moved(o, offset) for o in loaded.obstacles)


def _needed(source: SceneSource) -> list[str]:
    """The files of the data directory a scene is built from."""
    files = [source.benchmark, f"{source.originals}/obsmat.txt"]
    if source.static_outline:
        files += [f"{source.originals}/static.txt", f"{source.originals}/H.txt"]
    if source.map_xml:
        files.append(f"{source.originals}/map.xml")
    return files
