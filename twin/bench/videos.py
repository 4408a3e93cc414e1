"""The K worst episodes of each planner, re-run with a log and rendered (`twin bench report --video-worst K`).

A bench row holds everything that made its episode (window, replaced person, planner and parameters,
tangible, seed, timeout), and episodes are deterministic, so the worst ones are run again here with
the MCAP recorder and rendered from their logs as `twin render` does. "Worst": failures first
(collisions at the paper's instants before timeouts), then the closest approach to a person.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from twin.bench.summary import Group, group_of, sort_key, split_of_row


def worst(rows: list[dict[str, Any]], k: int) -> list[dict[str, Any]]:
    """The k worst started episodes of each table line (`summary.group_of`: split, tangible or not,
    planner and parameters), worst first, in name order."""
    groups: dict[Group, list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("status") == "ok":
            groups.setdefault(group_of(r), []).append(r)

    def badness(r: dict[str, Any]) -> tuple:
        closest = r.get("min_dist_instants_m")
        return (bool(r["success"]), not r["coll21_instants"], closest if closest is not None else float("inf"))

    return [r for key in sorted(groups, key=sort_key) for r in sorted(groups[key], key=badness)[:k]]


def name_of(row: dict[str, Any]) -> str:
    stem = Path(row["file"]).stem
    tangible = "_tangible" if row.get("tangible") else ""
    return f"{row['planner']}_{row['params_sha256'][:8]}{tangible}_{stem}_{row['start_frame']}_rep{row['rep']}"


def render(
    rows: list[dict[str, Any]],
    data_dir: Path,
    out: Path,
    options: Any,
    note: Callable[[str], None] = print,
) -> list[Path]:
    """Re-run each row's episode into `out/<name>.mcap` and render `out/<name>.mp4`; returns the videos.

    `options` is a `twin.render.VideoOptions`; the GL backend must be chosen before this is called.
    """
    from twin import logread, recording
    from twin import render as render_mod
    from twin.bench import episodes, windows

    by_key = windows.by_key(data_dir, {split_of_row(row) for row in rows})
    videos = []
    for row in rows:
        be = episodes.from_row(row, data_dir, by_key)
        log_path, video = out / f"{name_of(row)}.mcap", out / f"{name_of(row)}.mp4"
        rec = recording.Recorder(log_path, be.episode)
        result = be.episode.run(step_observers=(rec,))
        rec.finish(result)
        if result.metrics["min_person_distance_m"] is not None and row.get("min_dist_steps_m") is not None:
            if abs(result.metrics["min_person_distance_m"] - row["min_dist_steps_m"]) > 1e-9:
                note(f"note: {video.name}: the re-run differs from its row (another machine or version?)")
        render_mod.render_log(logread.read_log(log_path), video, options)
        videos.append(video)
    return videos
