"""Training and test windows from the ETH/UCY text files (leave-one-scene-out, 0.4 s steps).

Files are read by `planner.tracks.read_tracks`, the reader the twin's replay uses. Every file is
0.4 s per frame step except `biwi_eth*`, whose step is 2/3 s (`planner.tracks.seconds_per_step`): it
is resampled here onto the 0.4 s grid by linear interpolation in time, so one model step means the
same time everywhere.

A window is one agent at one frame f (its last observed step): 8 observed steps f-7..f and 12
predicted steps f+1..f+12, expressed in the agent's frame (origin at its position at f, x along its
heading at f, taken from its last displacement). Short histories are zero-padded with validity
masks. Its neighbours are the 5 nearest other people within 5 m at f, with their histories and
futures in the same frame. Goals are relabelled in hindsight (Hindsight Experience Replay): the
position the agent actually reached at the end of the window (`goal`), and a farther one where the
track goes on (`goal_far`, the last position up to 12 more steps on), so the model also learns goals
beyond its horizon (the robot's local goal is 3-10 m away).

Every window also carries the tracked velocity at its last observed instant (`vel`, `nb_vel`): the
velocity of the recording's segment the person is on then (at a sample the one arriving there, zero at
a first sample; `Sequence.vel`). The twin plans every
0.1 s between the dataset's samples, where its observations carry the velocity of the segment the
person is on (`twin.people.PeopleReplay.states`); windows read on a 0.1 s grid
(`read_sequence(..., grid_s=0.1)`) hold histories ending at every phase of the 0.4 s step, with that
same velocity, for models that take it as an input (`NIARConfig.velocity_input`). Their histories and
futures are still 0.4 s apart.

Shapes: N windows, O = 8 observed steps, T = 12 predicted steps, M = 5 neighbour slots.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from planner import tracks

STEP_S = 0.4  # the model's step
PHASE_GRID_S = 0.1  # the twin's control period: the grid of windows at every phase of a model step
OBS_STEPS = 8
PRED_STEPS = 12
MAX_NEIGHBOURS = 5
NEIGHBOUR_RADIUS_M = 5.0
# Below this displacement per step (m) the heading is undefined (standing); fall back further back.
_MIN_HEADING_STEP_M = 1e-3


@dataclass(frozen=True)
class Sequence:
    """One recorded sequence on a grid of `grid_s` (the model's 0.4 s step, or a whole fraction of
    it): F steps, P people (ids are per file)."""

    name: str
    xy: np.ndarray  # (F, P, 2) m, zero where invalid
    valid: np.ndarray  # (F, P) bool
    ped_ids: np.ndarray  # (P,) the file's ped ids
    grid_s: float = STEP_S
    # (F, P, 2) m/s, the tracked velocity at each grid instant: the velocity of the recording's segment
    # the person is on (at a sample the one arriving there; zero at a first sample), as the twin's
    # observations carry it. Across a gap inside a track (the benchmark files have none) positions and
    # velocity span the gap, where the twin shows nobody. Not given: the difference over one grid step
    # (set on construction), which is that velocity when every sample lies on the grid.
    vel: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.vel is None:
            moved = self.valid[1:] & self.valid[:-1]
            step = np.where(moved[..., None], (self.xy[1:] - self.xy[:-1]) / self.grid_s, 0.0)
            object.__setattr__(self, "vel", np.concatenate([np.zeros((1, *self.xy.shape[1:])), step]))

    @property
    def substeps(self) -> int:
        """Grid steps per model step (1 on the 0.4 s grid, 4 on the 0.1 s one)."""
        return grid_substeps(self.grid_s)


def grid_substeps(grid_s: float) -> int:
    """STEP_S / grid_s, which must be a whole number; ValueError otherwise."""
    n = round(STEP_S / grid_s)
    if n < 1 or abs(n * grid_s - STEP_S) > 1e-9:
        raise ValueError(f"grid_s must divide the model step {STEP_S} s into whole steps, got {grid_s}")
    return n


def read_sequence(path: Path, step_s: float | None = None, grid_s: float = STEP_S) -> Sequence:
    """Read one `frame ped x y` file onto a grid of `grid_s` (default the model's 0.4 s step).

    `step_s` is the time per frame step of the file (default: `tracks.seconds_per_step(path)`). Each
    track is linearly interpolated at the multiples of `grid_s` (from frame 0) inside its own time
    span, as the twin's replay moves people between samples; a file already on the grid (step 0.4 s,
    grid 0.4 s) comes back unchanged. A track whose span holds no grid point (possible after
    resampling, e.g. a single biwi_eth sample at frame 10, t = 0.667 s) is left out; a file with no
    sample on the grid at all raises ValueError. A malformed file raises `tracks.DatasetError` naming
    its line.
    """
    path = Path(path)
    grid_substeps(grid_s)
    step_s = tracks.seconds_per_step(path) if step_s is None else step_s
    track_set = tracks.read_tracks(path)
    ids = []
    grids = []
    for track in track_set.tracks:
        # grid index k: time / grid_s. Rounded when the file is on the grid, so float noise cannot
        # shift a sample by one step.
        k = track.frames / track_set.frame_step * (step_s / grid_s)
        grid = np.arange(math.ceil(k[0] - 1e-6), math.floor(k[-1] + 1e-6) + 1)
        if grid.size == 0:
            # resampled (biwi_eth), a short track can fall between two grid points: nothing to keep
            continue
        x = np.interp(grid, k, track.xy[:, 0])
        y = np.interp(grid, k, track.xy[:, 1])
        # the segment each grid instant is on: the first sample at or after it ends it (within the
        # rounding above), so at a sample it is the segment arriving there
        end = np.searchsorted(k, grid - 1e-6, side="left")
        start = np.maximum(end - 1, 0)
        span_s = np.maximum(k[end] - k[start], 1e-12)[:, None] * grid_s
        seg_vel = np.where((end > 0)[:, None], (track.xy[end] - track.xy[start]) / span_s, 0.0)
        ids.append(track.ped_id)
        grids.append((grid.astype(np.int64), np.stack([x, y], axis=-1), seg_vel))
    if not grids:
        raise ValueError(f"{path}: no track has a sample on the {grid_s} s grid")
    k0 = min(g[0][0] for g in grids)
    frames = max(g[0][-1] for g in grids) - k0 + 1
    xy = np.zeros((frames, len(ids), 2))
    vel = np.zeros((frames, len(ids), 2))
    valid = np.zeros((frames, len(ids)), dtype=bool)
    for p, (grid, pts, seg_vel) in enumerate(grids):
        xy[grid - k0, p] = pts
        vel[grid - k0, p] = seg_vel
        valid[grid - k0, p] = True
    return Sequence(path.stem, xy, valid, np.asarray(ids, dtype=np.int64), grid_s, vel)


@dataclass(frozen=True)
class Split:
    """The files of one leave-one-scene-out split (held-out scene's own folder of the benchmark)."""

    scene: str
    train: list[Path]
    val: list[Path]
    test: list[Path]


def scene_split(data_dir: Path, scene: str = "univ") -> Split:
    """Train on the other scenes (`<scene>/train`), validate on `<scene>/val`, test on `<scene>/test`.

    For univ the test files are students001 and students003.
    """
    root = Path(data_dir) / scene
    parts = {}
    for part in ("train", "val", "test"):
        files = sorted((root / part).glob("*.txt"))
        if not files:
            raise FileNotFoundError(
                f"{root / part}: no .txt files; is {data_dir} the ETH/UCY directory "
                f"(it must hold {scene}/train, {scene}/val, {scene}/test)?"
            )
        parts[part] = files
    return Split(scene, parts["train"], parts["val"], parts["test"])


def heading_at(xy: np.ndarray, valid: np.ndarray) -> float:
    """Heading (rad) of a track at its last sample, from the last displacement that is not ~0.

    xy (O, 2), valid (O,): oldest first, the last sample valid. A person who has not moved in the
    whole history gets heading 0 (any frame is as good as another for a standing person).
    """
    last = xy[-1]
    for i in range(len(xy) - 2, -1, -1):
        if not valid[i]:
            break
        d = last - xy[i]
        if math.hypot(d[0], d[1]) > _MIN_HEADING_STEP_M * (len(xy) - 1 - i):
            return math.atan2(d[1], d[0])
    return 0.0


def rotation(yaw_rad: np.ndarray) -> np.ndarray:
    """(..., 2, 2) matrices taking world vectors into a frame whose x axis points along yaw."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    return np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], -2)


@dataclass(frozen=True)
class Windows:
    """N training/test windows, each in its agent's frame (see the module docstring)."""

    hist: np.ndarray  # (N, O, 2) agent's observed positions, zero where invalid
    hist_valid: np.ndarray  # (N, O) bool
    fut: np.ndarray  # (N, T, 2) agent's positions after steps 1..T
    goal: np.ndarray  # (N, 2) hindsight goal: fut[:, -1]
    goal_far: np.ndarray  # (N, 2) hindsight goal up to T steps past the window (= goal where the track ends)
    nb_hist: np.ndarray  # (N, M, O, 2)
    nb_hist_valid: np.ndarray  # (N, M, O) bool
    nb_fut: np.ndarray  # (N, M, T, 2)
    nb_fut_valid: np.ndarray  # (N, M, T) bool
    vel: np.ndarray  # (N, 2) m/s, the agent's tracked velocity at its last observed instant (module docstring)
    nb_vel: np.ndarray  # (N, M, 2) m/s, the neighbours' (zero in empty slots)
    origin: np.ndarray  # (N, 2) world position of the agent at its last observed step
    yaw: np.ndarray  # (N,) its heading there (rad)
    sequence: np.ndarray  # (N,) index into the list of sequences the windows came from
    frame: np.ndarray  # (N,) grid step (of the sequence's grid) of the last observed instant
    person: np.ndarray  # (N,) column of the agent in its sequence

    def __len__(self) -> int:
        return int(self.hist.shape[0])

    def subset(self, index: np.ndarray) -> Windows:
        """The windows at `index` (an int or bool array)."""
        return Windows(*(getattr(self, f)[index] for f in self.__dataclass_fields__))

    def tensors(self) -> dict[str, torch.Tensor]:
        """All fields as torch tensors (float32 / bool / int64), for batching."""
        out = {}
        for f in self.__dataclass_fields__:
            a = getattr(self, f)
            out[f] = torch.as_tensor(a, dtype=torch.float32) if a.dtype.kind == "f" else torch.as_tensor(a)
        return out


def windows_from_sequence(
    seq: Sequence, min_observed: int = 2, seq_index: int = 0, frame_stride: int = 1
) -> list[dict[str, np.ndarray]]:
    """Every (frame, agent) window of one sequence; returned as per-window dicts (see `make_windows`).

    An agent qualifies at frame f if it is tracked at the last `min_observed` observed steps (at least 2,
    so it has a heading) and at all T predicted steps. On a grid finer than the model step a window
    ends at every grid step (every phase); its samples are one model step apart all the same.
    """
    if min_observed < 2 or min_observed > OBS_STEPS:
        raise ValueError(f"min_observed must be in [2, {OBS_STEPS}], got {min_observed}")
    n = seq.substeps
    # pad the start with untracked steps, so people seen from the first frame on get short,
    # zero-padded histories like everyone else
    pad = (OBS_STEPS - 1) * n
    xy = np.concatenate([np.zeros((pad, *seq.xy.shape[1:])), seq.xy])
    vel = np.concatenate([np.zeros((pad, *seq.xy.shape[1:])), seq.vel])
    valid = np.concatenate([np.zeros((pad, seq.valid.shape[1]), dtype=bool), seq.valid])
    seq = Sequence(seq.name, xy, valid, seq.ped_ids, seq.grid_s, vel)
    F, P = seq.valid.shape
    out = []
    for f in range(pad, F - PRED_STEPS * n, frame_stride):
        obs = slice(f - pad, f + 1, n)
        fut = slice(f + n, f + PRED_STEPS * n + 1, n)
        ok = seq.valid[obs][OBS_STEPS - min_observed :].all(0) & seq.valid[fut].all(0)
        now_valid = seq.valid[f]
        vel_world = np.where(now_valid[:, None], seq.vel[f], 0.0)  # the tracked velocity (Sequence.vel)
        for p in np.flatnonzero(ok):
            origin = seq.xy[f, p]
            yaw = heading_at(seq.xy[obs, p], seq.valid[obs, p])
            rot = rotation(np.asarray(yaw))

            def local(pts: np.ndarray, valid: np.ndarray, origin=origin, rot=rot) -> np.ndarray:
                return np.where(valid[..., None], (pts - origin) @ rot.T, 0.0)

            # neighbours: tracked now, within the radius, nearest first (ties by column)
            others = np.flatnonzero(now_valid)
            others = others[others != p]
            d = np.hypot(*(seq.xy[f, others] - origin).T) if len(others) else np.zeros(0)
            near = others[d <= NEIGHBOUR_RADIUS_M]
            dn = d[d <= NEIGHBOUR_RADIUS_M]
            near = near[np.lexsort((near, dn))][:MAX_NEIGHBOURS]
            nb_hist = np.zeros((MAX_NEIGHBOURS, OBS_STEPS, 2))
            nb_hist_valid = np.zeros((MAX_NEIGHBOURS, OBS_STEPS), dtype=bool)
            nb_fut = np.zeros((MAX_NEIGHBOURS, PRED_STEPS, 2))
            nb_fut_valid = np.zeros((MAX_NEIGHBOURS, PRED_STEPS), dtype=bool)
            nb_vel = np.zeros((MAX_NEIGHBOURS, 2))
            for m, q in enumerate(near):
                nb_vel[m] = vel_world[q] @ rot.T
                nb_hist_valid[m] = seq.valid[obs, q]
                nb_hist[m] = local(seq.xy[obs, q], nb_hist_valid[m])
                nb_fut_valid[m] = seq.valid[fut, q]
                nb_fut[m] = local(seq.xy[fut, q], nb_fut_valid[m])
            hist_valid = seq.valid[obs, p].copy()
            # a gap in the history (not seen in these files, but possible in others) ends it
            for i in range(OBS_STEPS - 2, -1, -1):
                if not hist_valid[i + 1]:
                    hist_valid[: i + 1] = False
                    break
            last_far = f + PRED_STEPS * n
            while last_far + n < F and last_far + n <= f + 2 * PRED_STEPS * n and seq.valid[last_far + n, p]:
                last_far += n
            fut_local = local(seq.xy[fut, p], np.ones(PRED_STEPS, dtype=bool))
            out.append(
                dict(
                    hist=local(seq.xy[obs, p], hist_valid),
                    hist_valid=hist_valid,
                    fut=fut_local,
                    goal=fut_local[-1],
                    goal_far=local(seq.xy[last_far, p], np.array(True)),
                    nb_hist=nb_hist,
                    nb_hist_valid=nb_hist_valid,
                    nb_fut=nb_fut,
                    nb_fut_valid=nb_fut_valid,
                    vel=vel_world[p] @ rot.T,
                    nb_vel=nb_vel,
                    origin=origin.copy(),
                    yaw=np.float64(yaw),
                    sequence=np.int64(seq_index),
                    frame=np.int64(f - pad),
                    person=np.int64(p),
                )
            )
    return out


def make_windows(sequences: list[Sequence], min_observed: int = 2, frame_stride: int = 1) -> Windows:
    """All windows of `sequences` (stacked; `Windows.sequence` indexes into the list)."""
    rows: list[dict[str, np.ndarray]] = []
    for i, seq in enumerate(sequences):
        rows.extend(windows_from_sequence(seq, min_observed, i, frame_stride))
    if not rows:
        raise ValueError(
            f"no windows: every track is shorter than {min_observed} observed + {PRED_STEPS} predicted steps"
        )
    fields = Windows.__dataclass_fields__
    return Windows(**{f: np.stack([r[f] for r in rows]) for f in fields})


def load_windows(files: list[Path], min_observed: int = 2, frame_stride: int = 1, grid_s: float = STEP_S) -> Windows:
    """Read `files` onto a grid of `grid_s` (see `read_sequence`) and cut them into windows."""
    return make_windows([read_sequence(f, grid_s=grid_s) for f in files], min_observed, frame_stride)


def rotate_batch(batch: dict[str, torch.Tensor], generator: torch.Generator, max_rad: float) -> dict[str, torch.Tensor]:
    """Rotation augmentation: turn each window about its agent by an angle uniform in [-max_rad, max_rad].

    Every positional field is rotated together (invalid entries stay zero), so the scene is
    unchanged up to the agent-frame convention; this teaches the model not to rely on the heading
    estimate, which is noisy for slow walkers. Returns a new dict; seeded by `generator`.
    """
    n = batch["hist"].shape[0]
    a = (torch.rand(n, generator=generator) * 2.0 - 1.0) * max_rad
    c, s = torch.cos(a), torch.sin(a)
    rot = torch.stack([torch.stack([c, -s], -1), torch.stack([s, c], -1)], -2)  # (N, 2, 2)
    out = dict(batch)
    for key in ("hist", "fut", "goal", "goal_far", "nb_hist", "nb_fut", "vel", "nb_vel"):
        if key not in batch:  # the velocities travel only to models that read them
            continue
        x = batch[key]
        shape = x.shape
        flat = x.reshape(n, -1, 2)
        out[key] = (flat @ rot.transpose(1, 2)).reshape(shape)
    return out


def choose_goals(batch: dict[str, torch.Tensor], generator: torch.Generator, p_far: float) -> torch.Tensor:
    """(N, 2) training goals: the window's end point, or with probability `p_far` the farther relabel."""
    n = batch["goal"].shape[0]
    far = torch.rand(n, generator=generator) < p_far
    return torch.where(far[:, None], batch["goal_far"], batch["goal"])
