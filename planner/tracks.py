"""ETH/UCY track files: the one reader, shared by the twin's replay and the training windows.

`read_tracks` parses and validates a track file into a `TrackSet` (numpy only: no MuJoCo, no
torch, so `twin check` and the training code use the same parser). Every problem is a
`DatasetError` that names the file, the line, what is wrong and what was expected.

Time base. The files carry frame ids, not times. One frame step of a file (the difference between
consecutive samples of a person, `TrackSet.frame_step`) lasts `seconds_per_step(path)`: 0.4 s for
every file except the benchmark's `biwi_eth*`, whose steps last 10/6 * 0.4 s = 2/3 s. `biwi_eth.txt`
is the ETH `seq_eth/obsmat.txt` (annotated every 6 frames = 0.4 s, its `info.txt`) re-interpolated at
frame ids that are multiples of 10 (the dataset's SOURCE.md, "biwi_eth time base"), so both files run
at 15 frames per second and a frame id means the same instant in either. The replay counts its
`start_s` from the file's first frame; the training windows sit on a 0.4 s grid counted from frame 0,
which in biwi_eth falls on every 6th frame, the original annotation instants.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

# Seconds per frame step: the benchmark's nominal 2.5 Hz (25 fps video, every 10th frame annotated).
STEP_S = 0.4
# biwi_eth*: one 10-frame step of the benchmark file spans 10 frames of a 6-frames-per-0.4 s obsmat.
ETH_STEP_S = 0.4 * 10.0 / 6.0


def seconds_per_step(path: Path | str) -> float:
    """The time (s) between consecutive samples of a person in the track file `path`.

    2/3 s for files named `biwi_eth*` (the benchmark's eth sequence), 0.4 s for every other file,
    ETH/UCY obsmat files included (seq_eth's obsmat steps 6 frames per 0.4 s).
    """
    return ETH_STEP_S if Path(path).name.startswith("biwi_eth") else STEP_S


TrackFormat = Literal["eth_ucy", "obsmat"]

# Columns per format: (number of columns, column index of x, column index of y, how a line looks).
# obsmat is `frame ped x z y vx vz vy`: the ground plane is (x, y) = columns 2 and 4; z is unused (0).
_FORMATS: dict[str, tuple[int, int, int, str]] = {
    "eth_ucy": (4, 2, 3, "frame_id ped_id x y"),
    "obsmat": (8, 2, 4, "frame ped_id x z y v_x v_z v_y"),
}

# Frame and ped ids are written as floats ("780.0"); beyond 2**53 a float no longer holds every
# integer, so such an id cannot be trusted to be the integer the annotator meant.
_MAX_EXACT_INT = 2**53


class DatasetError(ValueError):
    """A track file that cannot be used, with where and how to fix it.

    `str(err)` is `"{path}:{line}: {what} ({fix})"`; for problems of the whole file (missing,
    empty) there is no line and it is `"{path}: {what} ({fix})"`.
    """

    def __init__(self, path: Path, line: int | None, what: str, fix: str) -> None:
        self.path = Path(path)
        self.line = line
        self.what = what
        self.fix = fix
        where = f"{path}:{line}" if line is not None else f"{path}"
        super().__init__(f"{where}: {what} ({fix})")


def _readonly(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


@dataclass(frozen=True)
class Track:
    """One pedestrian's samples, in file order (strictly increasing frames).

    frames: (N,) int64 frame ids; xy: (N, 2) float64 dataset ground-plane position (m);
    lines: (N,) int64 1-based line numbers in the source file (for error messages downstream).
    """

    ped_id: int
    frames: np.ndarray
    xy: np.ndarray
    lines: np.ndarray


@dataclass(frozen=True)
class TrackSet:
    """A validated track file.

    `frame_step` is the frame-id difference between consecutive samples of a pedestrian (10 in the
    benchmark files, 6 in ETH's seq_eth obsmat); larger differences are exact multiples of it and
    mean the person was not seen in between. `first_frame` is the smallest frame id in the file,
    the origin of dataset time. `tracks` are sorted by ped id.
    """

    path: Path
    fmt: TrackFormat
    frame_step: int
    first_frame: int
    last_frame: int
    n_rows: int
    tracks: tuple[Track, ...]
    sources: tuple[Path, ...] = ()  # the files of a superposed recording (`superpose`); () for one file

    @property
    def name(self) -> str:
        """The file's name, or the names of a superposed recording's files joined by ' + '."""
        return " + ".join(p.name for p in self.sources) if self.sources else self.path.name

    @property
    def ped_ids(self) -> np.ndarray:
        """(N_peds,) int64, ascending."""
        return np.array([t.ped_id for t in self.tracks], dtype=np.int64)

    def track(self, ped_id: int) -> Track:
        """The track of `ped_id`; KeyError if the file has no such pedestrian."""
        for t in self.tracks:
            if t.ped_id == ped_id:
                return t
        raise KeyError(f"{self.name}: no pedestrian {ped_id}")


# A superposed recording numbers each file's people apart: ped id p of its k-th file becomes
# k * SUPERPOSE_ID_STRIDE + p (the first file's ids are kept).
SUPERPOSE_ID_STRIDE = 10_000


def superpose(sets: list[TrackSet]) -> TrackSet:
    """Several recordings replayed together on one clock, as one `TrackSet`.

    Frame ids are kept, so the files' frame 0s coincide (each UCY recording's whole file counts from
    0 or 10; a train or val cut does not start at 0, so superpose whole recordings); `first_frame` is
    the earliest of them and `path` the first file's. Ped ids are
    renumbered (`SUPERPOSE_ID_STRIDE`); `sources` lists the files. Raises `DatasetError` naming the
    file for one that cannot join: given twice, another format or frame step, frame ids off the
    common grid, or a ped id of SUPERPOSE_ID_STRIDE or more.
    """
    if not sets:
        raise ValueError("superpose: no recordings given")
    first = sets[0]
    paths = [t.path.resolve() for t in sets]
    twice = next((t for t, p in zip(sets, paths) if paths.count(p) > 1), None)
    if twice is not None:
        raise DatasetError(twice.path, None, "given twice", "superpose each recording once")
    start = min(t.first_frame for t in sets)
    tracks: list[Track] = []
    for k, t in enumerate(sets):
        if t.fmt != first.fmt or t.frame_step != first.frame_step:
            raise DatasetError(
                t.path,
                None,
                f"format {t.fmt!r} with frame step {t.frame_step} cannot be superposed on {first.path.name} "
                f"(format {first.fmt!r}, frame step {first.frame_step})",
                "superpose recordings of one format and frame step",
            )
        if (t.first_frame - start) % t.frame_step:
            raise DatasetError(
                t.path,
                int(t.tracks[0].lines.min()),
                f"frame ids start at {t.first_frame}, off the grid of frame {start} plus multiples of {t.frame_step}",
                "superposed recordings need frame ids on one grid",
            )
        big = [tr for tr in t.tracks if tr.ped_id >= SUPERPOSE_ID_STRIDE or tr.ped_id < 0]
        if big:
            raise DatasetError(
                t.path,
                int(big[0].lines[0]),
                f"ped_id {big[0].ped_id} is outside 0..{SUPERPOSE_ID_STRIDE - 1}",
                f"a superposed recording renumbers ped ids as file index x {SUPERPOSE_ID_STRIDE} + id",
            )
        tracks.extend(dataclasses.replace(tr, ped_id=k * SUPERPOSE_ID_STRIDE + tr.ped_id) for tr in t.tracks)
    return TrackSet(
        path=first.path,
        fmt=first.fmt,
        frame_step=first.frame_step,
        first_frame=start,
        last_frame=max(t.last_frame for t in sets),
        n_rows=sum(t.n_rows for t in sets),
        tracks=tuple(tracks),
        sources=tuple(t.path for t in sets),
    )


def read_recording(paths: list[Path], fmt: TrackFormat = "eth_ucy") -> TrackSet:
    """`read_tracks` of one file, or the `superpose` of several."""
    if len(paths) == 1:
        return read_tracks(paths[0], fmt)
    return superpose([read_tracks(p, fmt) for p in paths])


def _parse_int(token: str, value: float, path: Path, line: int, field: str) -> int:
    if not value.is_integer() or abs(value) >= _MAX_EXACT_INT:
        raise DatasetError(
            path,
            line,
            f"{field} is {token!r}, not an integer",
            f"{field} must be a whole number, written like '780' or '780.0'",
        )
    return int(value)


def read_tracks(path: Path, fmt: TrackFormat = "eth_ucy") -> TrackSet:
    """Read and validate a pedestrian track file.

    fmt "eth_ucy": 4 whitespace-separated columns `frame_id ped_id x y` (the benchmark files).
    fmt "obsmat": 8 columns `frame ped x z y vx vz vy` (ETH/UCY originals); x and y are columns 2
    and 4 (0-based), the velocity columns are ignored (the replay differentiates positions).
    Blank lines are skipped. Raises `DatasetError` for: missing or empty file, wrong column count,
    a field that is not a number, NaN/inf, non-integer frame or ped id, a duplicate (frame, ped),
    frames going backwards within a pedestrian's track, frames going backwards across the file
    (eth_ucy only: the benchmark files are sorted by frame, while OpenTraj's UCY obsmat files are
    grouped by pedestrian, so obsmat only requires each track to be in order), and a frame step
    that is not a whole multiple of the file's step.
    """
    path = Path(path)
    if fmt not in _FORMATS:
        raise ValueError(f"unknown track format {fmt!r}; expected one of {sorted(_FORMATS)}")
    n_cols, ix, iy, layout = _FORMATS[fmt]
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise DatasetError(
            path,
            None,
            "file not found",
            "check the dataset directory (TWIN_DATA or the scenario's data path) and the file name",
        ) from None
    except UnicodeDecodeError as e:
        raise DatasetError(path, None, f"not a text file ({e.reason})", f"expected lines '{layout}'") from None

    names = layout.split()
    rows_frame: list[int] = []
    rows_ped: list[int] = []
    rows_xy: list[tuple[float, float]] = []
    rows_line: list[int] = []
    seen: dict[tuple[int, int], int] = {}  # (frame, ped) -> line
    last_of_ped: dict[int, tuple[int, int]] = {}  # ped -> (frame, line) of its latest sample
    prev_frame: tuple[int, int] | None = None  # (frame, line) of the previous row
    for line_no, raw in enumerate(text.splitlines(), start=1):
        tokens = raw.split()
        if not tokens:
            continue
        if len(tokens) != n_cols:
            raise DatasetError(
                path,
                line_no,
                f"{len(tokens)} columns instead of {n_cols}",
                f"expected '{layout}' for fmt={fmt!r}",
            )
        values: list[float] = []
        for col, token in enumerate(tokens):
            try:
                v = float(token)
            except ValueError:
                raise DatasetError(
                    path,
                    line_no,
                    f"column {col + 1} ({names[col]}) is {token!r}, not a number",
                    f"expected '{layout}' with decimal numbers",
                ) from None
            if not math.isfinite(v):
                raise DatasetError(
                    path,
                    line_no,
                    f"column {col + 1} ({names[col]}) is {token!r}, not a finite number",
                    "every value must be a finite number; drop or re-annotate this sample",
                )
            values.append(v)
        frame = _parse_int(tokens[0], values[0], path, line_no, names[0])
        ped = _parse_int(tokens[1], values[1], path, line_no, names[1])

        first_line = seen.get((frame, ped))
        if first_line is not None:
            raise DatasetError(
                path,
                line_no,
                f"duplicate row: frame {frame} ped_id {ped} also at line {first_line}",
                "each pedestrian has at most one sample per frame; remove one of the two lines",
            )
        seen[(frame, ped)] = line_no
        last = last_of_ped.get(ped)
        if last is not None and frame < last[0]:
            raise DatasetError(
                path,
                line_no,
                f"frame {frame} of ped_id {ped} goes backwards after its frame {last[0]} at line {last[1]}",
                "each pedestrian's samples must be in increasing frame order",
            )
        if fmt == "eth_ucy" and prev_frame is not None and frame < prev_frame[0]:
            raise DatasetError(
                path,
                line_no,
                f"frame {frame} goes backwards after frame {prev_frame[0]} at line {prev_frame[1]}",
                "the file must be sorted by frame_id",
            )
        last_of_ped[ped] = (frame, line_no)
        prev_frame = (frame, line_no)
        rows_frame.append(frame)
        rows_ped.append(ped)
        rows_xy.append((values[ix], values[iy]))
        rows_line.append(line_no)

    if not rows_frame:
        raise DatasetError(path, None, "file is empty (no data lines)", f"expected lines '{layout}'")

    frames = np.asarray(rows_frame, dtype=np.int64)
    peds = np.asarray(rows_ped, dtype=np.int64)
    xy = np.asarray(rows_xy, dtype=np.float64).reshape(-1, 2)
    lines = np.asarray(rows_line, dtype=np.int64)

    # Group by pedestrian, keeping file order within each group (each group is already in
    # increasing frame order, checked above).
    order = np.argsort(peds, kind="stable")
    peds_s, frames_s, xy_s, lines_s = peds[order], frames[order], xy[order], lines[order]
    starts = np.flatnonzero(np.r_[True, peds_s[1:] != peds_s[:-1]])
    ends = np.r_[starts[1:], len(peds_s)]

    # Frame step: the most common difference between consecutive samples of one pedestrian (the
    # smallest such if tied). Not the smallest difference: one stray row at half the step would
    # then turn every other step of the file into a gap.
    same_ped = peds_s[1:] == peds_s[:-1]
    steps = frames_s[1:] - frames_s[:-1]  # between rows i and i + 1 of the grouped arrays
    diffs = steps[same_ped]
    if diffs.size == 0:
        raise DatasetError(
            path,
            int(lines.min()),
            "cannot detect the frame step: no pedestrian has two samples",
            "a replay needs at least one pedestrian seen in two frames",
        )
    counts = Counter(diffs.tolist())
    step = min(counts, key=lambda d: (-counts[d], d))
    bad = np.flatnonzero(same_ped & (steps % step != 0))
    if bad.size:
        k = bad[np.argmin(lines_s[bad + 1])] + 1  # the offending sample that comes first in the file
        raise DatasetError(
            path,
            int(lines_s[k]),
            f"frame step {int(frames_s[k] - frames_s[k - 1])} of ped_id {int(peds_s[k])} (frame "
            f"{int(frames_s[k - 1])} at line {int(lines_s[k - 1])} to frame {int(frames_s[k])}) is not a "
            f"multiple of the file's frame step {step}",
            f"the step is detected from {counts[step]} of {diffs.size} steps; gaps must be whole multiples of it",
        )

    tracks = tuple(
        Track(
            ped_id=int(peds_s[a]),
            frames=_readonly(frames_s[a:b].copy()),
            xy=_readonly(xy_s[a:b].copy()),
            lines=_readonly(lines_s[a:b].copy()),
        )
        for a, b in zip(starts, ends)
    )
    return TrackSet(
        path=path,
        fmt=fmt,
        frame_step=int(step),
        first_frame=int(frames.min()),
        last_frame=int(frames.max()),
        n_rows=int(frames.size),
        tracks=tracks,
    )
