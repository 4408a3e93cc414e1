"""The benchmark's windows: the paper's 412 UNIV scenes, cut from the two univ test files.

A window is a sequence of `SEQUENCE_STEPS` = 77 dataset steps (0.4 s each; one step = `frame_step`
frame ids, 10 in these files) starting at `start_frame`: steps 0..7 are observed (8 positions, the
robot takes over at step 7, `observed_end_frame`), the replaced person's goal is their position at
step 56 (`goal_frame`, 49 steps = 19.6 s after the takeover), and the last 20 steps are the extra
time the authors' episodes run on. A person is a candidate of the window when they are present at
every step from 0 to 56 and their positions at steps 7 and 56 are at least 8 m apart. A window is
kept when it has at least 2 candidates. Windows start at every step; the last start is the one the
authors' loop reaches, which is one step short (its sequence ends at the file's last frame).

These rules are the authors' loader (README.md here gives the file and line of each, and how the
paper's text differs); on univ/test they give 261 + 151 = 412 windows. The list is a pure function
of the two data files; `WINDOWS_VERSION` names these rules, and `digest` pins the list they give.

Splits (`SPLITS`): "test" is the paper's benchmark above. "tune" is the same protocol on recordings
that are not the test: the univ training/validation recording (uni_examples) and ZARA 01-03, where
planners may be tuned. Those scenes are sparser (about 11 people on stage at a takeover against
UNIV's 53), so a tune window needs 1 candidate, not 2: with 2, ZARA keeps 26 windows, with 1, 96.
uni_examples keeps none either way (nobody there stays 22.8 s and walks 8 m); it is listed so that
the count says so. "tune-dense" is the same recordings replayed together as one (`DENSE_TUNE_FILES`,
`recording_files`), a crowd of about 27 at a takeover, nearer the test's 48; each person's sequence
still ends within their own file. "scenes" is the same protocol on the four recordings whose static
obstacles `twin.scenes` rebuilds (ETH, HOTEL, ZARA 01 and 02: their benchmark files, the same rules as
"tune"), replayed among those obstacles (`Split.scenes`): 82 windows, where the other splits replay
empty floors as the paper does. ZARA 01 and 02 are tune recordings too; a row's `split` says which
was run.
"""

from __future__ import annotations

import functools
import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twin.people import SUPERPOSE_ID_STRIDE, TrackSet, read_recording

# Bump when a rule below changes, so results made under other rules are never mixed with these.
WINDOWS_VERSION = 1

UNIV_TEST_FILES = ("univ/test/students001.txt", "univ/test/students003.txt")
# Not the test: the univ split's own training/validation recording and the three ZARA recordings (ZARA 03
# exists only as its training and validation cuts).
TUNE_FILES = (
    "univ/train/uni_examples_train.txt",
    "univ/val/uni_examples_val.txt",
    "zara1/test/crowds_zara01.txt",
    "zara2/test/crowds_zara02.txt",
    "univ/train/crowds_zara03_train.txt",
    "univ/val/crowds_zara03_val.txt",
)
# Not the test either: the same recordings replayed together (`recording_files`), for a crowd nearer the
# test's density. ZARA 01-03 were filmed by one camera and uni_examples at the UNIV site, and the UCY
# files share one frame (SOURCE.md), so the people walk one floor; they do not see each other. The
# train and val files of uni_examples and ZARA 03 are one recording cut in time, so their whole files
# (`raw/all_data`, the two cuts' rows exactly) are used: four recordings whose frame ids count from 0 or 10.
DENSE_TUNE_FILES = (
    "raw/all_data/uni_examples.txt",
    "zara1/test/crowds_zara01.txt",
    "zara2/test/crowds_zara02.txt",
    "raw/all_data/crowds_zara03.txt",
)
RECORDING_SEP = "+"  # joins the files of a superposed recording in a window's `file`
DENSE_TUNE_RECORDING = RECORDING_SEP.join(DENSE_TUNE_FILES)
STEP_S = 0.4  # one dataset step (the files' 10 frame ids) in seconds
TAKEOVER_STEP = 7  # last observed step: steps 0..7 (8 positions, 3.2 s) are observed
GOAL_STEP = 56  # the person's position here is the robot's goal (7 observed + 50 - 1)
SEQUENCE_STEPS = 77  # 7 observed + 50 + 20 extra steps
MIN_START_GOAL_M = 8.0  # candidate: >= this far between the takeover and goal positions
MIN_CANDIDATES = 2  # window kept with at least this many candidates


# The benchmark files of the scenes `twin.scenes` rebuilds (its SCENES' `benchmark`; a test holds them equal).
SCENE_FILES = (
    "eth/test/biwi_eth.txt",
    "hotel/test/biwi_hotel.txt",
    "zara1/test/crowds_zara01.txt",
    "zara2/test/crowds_zara02.txt",
)


@dataclass(frozen=True)
class Split:
    """A list of windows: these files, each window kept with at least `min_candidates` candidates;
    `scenes`: the episodes replay each file among its recording's static obstacles (`twin.scenes`)."""

    files: tuple[str, ...]
    min_candidates: int
    scenes: bool = False


SPLITS = {
    "test": Split(UNIV_TEST_FILES, MIN_CANDIDATES),  # the paper's 412 windows
    "tune": Split(TUNE_FILES, 1),  # for tuning; never the test recordings
    "tune-dense": Split((DENSE_TUNE_RECORDING,), 1),  # the tune recordings superposed
    "scenes": Split(SCENE_FILES, 1, scenes=True),  # ETH, HOTEL, ZARA 01-02 among their obstacles
}


@dataclass(frozen=True)
class Window:
    """One benchmark scene; frames are the data file's frame ids, `candidates` its ped ids (ascending)."""

    file: str  # relative to the data directory, '/'-separated, e.g. "univ/test/students001.txt"
    start_frame: int
    observed_end_frame: int  # the takeover: the last observed frame
    goal_frame: int  # the replaced person's position here is the goal
    end_frame: int  # the last frame of the sequence (the file's last frame for a short last one)
    candidates: tuple[int, ...]  # people who may be replaced (present throughout, >= 8 m start to goal)

    def line(self) -> str:
        """The window as one line of the canonical list (tab-separated, ids comma-separated)."""
        ids = ",".join(str(p) for p in self.candidates)
        return (
            f"{self.file}\t{self.start_frame}\t{self.observed_end_frame}\t{self.goal_frame}\t{self.end_frame}\t{ids}\n"
        )


def file_windows(data_dir: Path, file: str, min_candidates: int = MIN_CANDIDATES) -> tuple[Window, ...]:
    """The windows of one recording (`file` relative to `data_dir`: a `frame ped x y` file, or files
    joined by '+', `recording_files`), in start order, each with at least `min_candidates` candidates.

    Raises `twin.people.DatasetError` (file and line) for a file that cannot be read.
    """
    tracks = recording_tracks(data_dir, file)
    step = tracks.frame_step
    n_steps = (tracks.last_frame - tracks.first_frame) // step + 1
    # Everyone on the file's time grid: present[k, p] and xy[k, p] at frame first_frame + k * step.
    present = np.zeros((n_steps, len(tracks.tracks)), dtype=bool)
    xy = np.zeros((n_steps, len(tracks.tracks), 2))
    for p, track in enumerate(tracks.tracks):
        k = (track.frames - tracks.first_frame) // step
        present[k, p] = True
        xy[k, p] = track.xy
    ped_ids = tracks.ped_ids
    # The authors' last start, per person: the sequence ends no later than the last step of the person's own
    # file (in a superposed recording the files end at different times; `superpose` numbers them apart).
    source = ped_ids // SUPERPOSE_ID_STRIDE if tracks.sources else np.zeros(len(ped_ids), dtype=np.int64)
    source_last = {int(k): max(t.frames[-1] for t, s in zip(tracks.tracks, source) if s == k) for k in set(source)}
    last_start_of = np.array([(source_last[int(k)] - tracks.first_frame) // step for k in source]) - SEQUENCE_STEPS + 2

    span = GOAL_STEP + 1  # steps 0..56 must all be present
    # cum[s + span] - cum[s]: how many of the steps s..s+span-1 each person is present at
    cum = np.concatenate([np.zeros((1, present.shape[1]), dtype=np.int64), np.cumsum(present, axis=0)])
    # The authors' loop starts a sequence at every step up to n - 76, the last one a step short.
    last_start = n_steps - SEQUENCE_STEPS + 1
    windows = []
    for s in range(0, last_start + 1):
        throughout = cum[s + span] - cum[s] == span
        apart = np.hypot(*(xy[s + TAKEOVER_STEP] - xy[s + GOAL_STEP]).T) >= MIN_START_GOAL_M
        chosen = ped_ids[throughout & apart & (s <= last_start_of)]
        if chosen.size < min_candidates:
            continue
        frame = tracks.first_frame + s * step
        end = min(s + SEQUENCE_STEPS - 1, n_steps - 1)
        windows.append(
            Window(
                file=file,
                start_frame=frame,
                observed_end_frame=frame + TAKEOVER_STEP * step,
                goal_frame=frame + GOAL_STEP * step,
                end_frame=tracks.first_frame + end * step,
                candidates=tuple(int(p) for p in chosen),
            )
        )
    return tuple(windows)


def recording_files(file: str) -> tuple[str, ...]:
    """The data files of a window's recording: one file, or those a superposed recording joins with
    '+' (replayed together on one clock, the k-th file's ped id p numbered k * 10000 + p:
    `planner.tracks.superpose`)."""
    return tuple(file.split(RECORDING_SEP))


def recording_tracks(data_dir: Path, file: str) -> TrackSet:
    """The tracks of a window's recording (`recording_files`), `file` relative to `data_dir`; read once
    per process (the windows, every takeover and every analysis of a recording share them; a
    `TrackSet` is read-only)."""
    return _read_recording(Path(data_dir).resolve(), file)


@functools.lru_cache(maxsize=8)
def _read_recording(data_dir: Path, file: str) -> TrackSet:
    return read_recording([data_dir / f for f in recording_files(file)])


def univ_windows(data_dir: Path) -> tuple[Window, ...]:
    """The benchmark's windows: students001's then students003's, each in start order."""
    return split_windows(data_dir, "test")


def split_windows(data_dir: Path, split: str) -> tuple[Window, ...]:
    """The windows of a split (`SPLITS`): file by file in the split's order, each in start order."""
    rules = SPLITS[split]
    return tuple(w for file in rules.files for w in file_windows(data_dir, file, rules.min_candidates))


def by_key(data_dir: Path, splits: set[str]) -> dict[tuple[str, int], Window]:
    """The windows of those splits by (file, start_frame), as rows name them."""
    return {(w.file, w.start_frame): w for s in sorted(splits) for w in split_windows(data_dir, s)}


def split_of(file: str) -> str:
    """The first split a window's file belongs to (rows written before rows carried their split were of the
    splits without scenes, which share no file); ValueError for a file in none."""
    for name, rules in SPLITS.items():
        if file in rules.files:
            return name
    raise ValueError(f"{file!r} is in no bench split ({', '.join(SPLITS)})")


def canonical_text(windows: tuple[Window, ...]) -> str:
    """The list as text, one `Window.line` per window, in the given order."""
    return "".join(w.line() for w in windows)


def digest(windows: tuple[Window, ...]) -> str:
    """SHA-256 (hex) of `canonical_text`: identifies the list a result was made on."""
    return hashlib.sha256(canonical_text(windows).encode("utf-8")).hexdigest()
