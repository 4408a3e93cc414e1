"""`twin bench report RESULTS`: Table 1 from a results file, beside the paper's, with plots.

    twin bench report renders/bench/results.jsonl [--out DIR] [--compare paper|none] [--video-worst K]

Writes into DIR (default: the results file's folder) `table.md` (each planner's rates with 95 %
Wilson intervals, the paper's row under it), `summary.json` (`summary.summarize`), and PNG plots:
`rates.png` (success and collision rates with their intervals, the paper's values marked),
`distributions.png` (time to goal, closest approach at the 0.4 s instants, path ratio) and
`plan_times.png` (the planners' median step times per episode). Every file is written atomically.
With `--video-worst K`, the K worst episodes of each planner are run again with a log and rendered
into DIR/videos/ (`twin/bench/videos.py`; needs the data directory and OpenGL, as `twin render`).
"""

from __future__ import annotations

import argparse
import io
import json
import sys
from pathlib import Path
from typing import Any

from planner import atomic
from twin.bench import paper, summary

EXIT_OK, EXIT_BAD_INPUT = 0, 2
# (summary key, paper column, label) of the table's rate columns, in Table 1's order
RATE_COLUMNS = (
    ("success", "success", "Success"),
    ("coll21_instants", "coll21", "Coll<0.21"),
    ("coll31_instants", "coll31", "Coll<0.31"),
    ("timeout", "timeout", "Timeout"),
    ("fb", "fb", "FB"),
)


def main(argv: list[str]) -> int:
    p = argparse.ArgumentParser(prog="twin bench report", description="Table 1 and plots from a bench's results")
    p.add_argument("results", type=Path, help="a results.jsonl written by twin bench")
    p.add_argument(
        "--out", type=Path, default=None, help="folder for table.md, summary.json, *.png (default: beside RESULTS)"
    )
    p.add_argument(
        "--compare", choices=("paper", "none"), default="paper", help="put the paper's row under each planner's"
    )
    p.add_argument(
        "--video-worst", type=int, default=0, metavar="K", help="also render each planner's K worst episodes"
    )
    p.add_argument("--data-dir", type=Path, default=None, help="ETH/UCY data directory, for --video-worst ($TWIN_DATA)")
    args = p.parse_args(argv)
    options = None
    if args.video_worst:  # the GL backend is chosen before anything imports mujoco
        try:
            options = video_options(args)
        except ValueError as e:
            print(f"error: {e}", file=sys.stderr)
            return EXIT_BAD_INPUT
    from twin.bench import runner

    out = args.out if args.out is not None else args.results.parent
    try:
        if not args.results.is_file():
            raise ValueError(f"{args.results}: no such results file (twin bench writes DIR/results.jsonl)")
        rows = runner.read_rows(args.results)
        if not rows:
            raise ValueError(f"{args.results}: holds no finished episode")
        atomic.check_writable(out, "--out", folder=True)
    except ValueError as e:  # OutputPathError among them
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    publish(rows, out, args.compare == "paper", args.results, args.video_worst, args.data_dir, options)
    return EXIT_OK


def publish(
    rows: list[dict[str, Any]],
    out: Path,
    compare: bool,
    source: Path | None,
    video_worst: int = 0,
    data_dir: Path | None = None,
    options: Any = None,
) -> None:
    """Write the report of `rows` into `out`, and with `options` (`video_options`) the `video_worst`
    worst episodes of each planner as videos in `out/videos`; says what it wrote."""
    written = write(rows, out, compare=compare, source=source)
    print(f"wrote {', '.join(str(p) for p in written)}")
    if options is not None and video_worst > 0:
        from twin.bench import videos

        chosen = videos.worst(rows, video_worst)
        made = videos.render(chosen, data_dir, out / "videos", options, note=lambda m: print(m, file=sys.stderr))
        print(f"wrote {len(made)} videos into {out / 'videos'} (the {video_worst} worst of each planner)")


def video_options(args: argparse.Namespace):
    """The videos' settings, after choosing the GL backend (so before anything imports mujoco), from
    args' video_worst and data_dir (resolved in place); ValueError for bad flags or no GL."""
    from twin import gl
    from twin import scenario as scenario_mod

    if args.video_worst < 0:
        raise ValueError(f"--video-worst must be >= 0, got {args.video_worst}")
    given = scenario_mod.data_dir_of(args.data_dir)
    if given is None:
        raise ValueError("--video-worst re-runs episodes: pass --data-dir DIR or set TWIN_DATA=DIR")
    try:
        scenario_mod.check_data_dir(given)
    except scenario_mod.DataDirError as e:
        raise ValueError(str(e)) from None
    args.data_dir = given
    try:
        gl.select_backend(note=lambda message: print(f"note: {message}", file=sys.stderr))
    except gl.GLBackendError as e:
        raise ValueError(str(e)) from None
    from twin import render

    return render.VideoOptions(camera="topdown")  # the crowd around the robot, seen from above


def write(rows: list[dict[str, Any]], out: Path, compare: bool, source: Path | None = None) -> list[Path]:
    """Write the report of `rows` into `out`; returns the files written."""
    table = summary.summarize(rows)
    files = {
        "table.md": markdown(table, compare, source).encode(),
        "summary.json": (json.dumps(table, indent=2, sort_keys=True) + "\n").encode(),
        "rates.png": _rates_png(table, compare),
        "distributions.png": _distributions_png(rows),
        "plan_times.png": _plan_times_png(rows),
    }
    for name, payload in files.items():
        atomic.write_bytes(out / name, payload)
    return [out / name for name in files]


def _pct(cell: dict[str, Any]) -> str:
    if cell["rate"] is None:
        return "–"
    low, high = cell["ci95"]
    return f"{100 * cell['rate']:.1f} [{100 * low:.1f}–{100 * high:.1f}]"


def _paper_row(entry: dict[str, Any], compare: bool) -> dict[str, float] | None:
    """The paper's row to set beside a table line: only for test lines with intangible people, the
    paper's protocol; None where it has no such planner or `compare` is off."""
    if not compare or entry["split"] != "test" or entry["tangible"]:
        return None
    return paper.row(entry["planner"])


def markdown(table: dict[str, dict[str, Any]], compare: bool, source: Path | None = None) -> str:
    """Table 1 as Markdown: a row per planner (rates in % with 95 % Wilson intervals over episodes)."""
    scenes = any(e["split"] == "scenes" for e in table.values())
    head = [label for _, _, label in RATE_COLUMNS] + ["maxFB", "ms/step", "No contact", "Knocked over"]
    head += ["Touched obstacle"] * scenes + ["episodes"]
    lines = [
        f"# {'Bench' if scenes else 'UNIV benchmark'}{f' ({source})' if source else ''}",
        "",
        "Rates in % over the episodes that started, with 95 % Wilson intervals; collisions are centre distances at",
        "the dataset's 0.4 s instants (the paper's rule), success within 0.5 m of the goal with no such collision;",
        "maxFB is the largest robot/person path ratio in %; ms/step is the median of the episodes' median wall-clock",
        "plan times on this machine (the paper's on an RTX 2080Ti). No contact: success with no robot geom ever",
        "overlapping a person (counted with intangible people too); knocked over: people tipped the robot (tangible",
        "people only)."
        + (" Rows marked *paper* are Table 1 of the paper, as reported (intangible people)." if compare else "")
        + (" Touched obstacle: a robot geom touched a wall (the scenes split's real obstacles)." if scenes else ""),
        "",
        "| planner | " + " | ".join(head) + " |",
        "|---|" + "---|" * len(head),
    ]
    for e in table.values():
        name = summary.label(e, code=True)
        cells = [_pct(e[key]) for key, _, _ in RATE_COLUMNS]
        cells.append("–" if e["max_fb"] is None else f"{100 * e['max_fb']:.0f}")
        cells.append("–" if e["plan_ms_median"] is None else f"{e['plan_ms_median']:.1f}")
        cells.append(_pct(e["success_no_contact"]))
        cells.append(_pct(e["tipped_over"]) if e["tangible"] else "–")
        if scenes:
            touched = e.get("obstacle_contact")
            cells.append(_pct(touched) if e["split"] == "scenes" and touched and touched["rate"] is not None else "–")
        cells.append(f"{e['ran']}" + (f" ({e['cannot_start']} could not start)" if e["cannot_start"] else ""))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
        ref = _paper_row(e, compare)
        if ref is not None:
            ref_cells = [f"{ref[col]:.1f}" for _, col, _ in RATE_COLUMNS]
            ref_cells += [f"{ref['max_fb']:.0f}", f"{ref['runtime_ms']:.1f}", "–", "–"] + ["–"] * scenes + ["412 x 10"]
            lines.append("| *paper* | " + " | ".join(ref_cells) + " |")
    lines += _forecast_table(table)
    return "\n".join(lines) + "\n"


def _forecast_table(table: dict[str, dict[str, Any]]) -> list[str]:
    """The planners' own forecasts of the people against what they then did (metrics.forecast_errors)."""
    scored = [e for e in table.values() if e.get("pred_ade_m") is not None]
    if not scored:
        return []

    def m(x: float | None) -> str:
        return "–" if x is None else f"{x:.3f}"

    lines = [
        "",
        "Closed-loop forecasts: each control step's forecast of the planned-with people, over its whole horizon,",
        "against the replay (metrics in m, means over episodes; ADE also over the episodes with and without a",
        "collision < 0.2 m at the instants).",
        "",
        "| planner | ADE | FDE | ADE, collided | ADE, no collision | episodes scored |",
        "|---|---|---|---|---|---|",
    ]
    for e in scored:
        cells = [e["pred_ade_m"], e["pred_fde_m"], e["pred_ade_m_collided"], e["pred_ade_m_not_collided"]]
        row = f"| {summary.label(e, code=True)} | " + " | ".join(m(c) for c in cells)
        lines.append(row + f" | {e['pred_n']} of {e['ran']} |")
    return lines


def _png(fig) -> bytes:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")  # files only; no display is needed or touched
    import matplotlib.pyplot as plt

    return plt


def _panel_width(lines: int) -> float:
    # inches per panel: room for each line's slanted label once there are more than a handful
    return max(4.0, 0.42 * lines)


def _rates_png(table: dict[str, dict[str, Any]], compare: bool) -> bytes:
    plt = _pyplot()
    keys = [
        ("success", "success", "success"),
        ("coll21_instants", "coll21", "coll<0.21"),
        ("coll31_instants", "coll31", "coll<0.31"),
    ]
    fig, axes = plt.subplots(1, len(keys), figsize=(_panel_width(len(table)) * len(keys), 4.5), sharey=True)
    names = [summary.short_label(e) for e in table.values()]
    for ax, (key, col, label) in zip(axes, keys):
        for i, e in enumerate(table.values()):
            cell = e[key]
            if cell["rate"] is None:
                continue
            low, high = cell["ci95"]
            ax.errorbar(
                [i],
                [100 * cell["rate"]],
                yerr=[[100 * (cell["rate"] - low)], [100 * (high - cell["rate"])]],
                fmt="o",
                color="tab:blue",
                capsize=4,
                label="twin (95 % CI)" if i == 0 else None,
            )
            ref = _paper_row(e, compare)
            if ref is not None:
                ax.plot([i], [ref[col]], "x", color="tab:red", markersize=9, label="paper" if i == 0 else None)
        ax.set_title(label)
        ax.set_xticks(range(len(names)), names, rotation=60, ha="right", fontsize=8)
        ax.set_ylim(0, 100)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("% of episodes")
    axes[0].legend(loc="best", fontsize=8)
    return _png(fig)


def _by_planner(rows: list[dict[str, Any]], key: str, only_success: bool = False) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for r in rows:
        if r.get("status") != "ok" or (only_success and not r.get("success")) or r.get(key) is None:
            continue
        out.setdefault(summary.short_label(r), []).append(float(r[key]))
    return out


def _boxes(ax, data: dict[str, list[float]], title: str, unit: str) -> None:
    names = sorted(data)
    if names:
        ax.boxplot([data[n] for n in names], showfliers=True)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=60, ha="right", fontsize=8)
    ax.set_title(title)
    ax.set_ylabel(unit)
    ax.grid(axis="y", alpha=0.3)


def _distributions_png(rows: list[dict[str, Any]]) -> bytes:
    plt = _pyplot()
    lines = len(_by_planner(rows, "min_dist_instants_m"))
    fig, axes = plt.subplots(1, 3, figsize=(max(13.0, 3 * _panel_width(lines)), 4.8))
    _boxes(axes[0], _by_planner(rows, "time_to_goal_05_s", only_success=True), "time to goal (successes)", "s")
    _boxes(axes[1], _by_planner(rows, "min_dist_instants_m"), "closest approach at the 0.4 s instants", "m")
    axes[1].axhline(0.2, color="tab:red", lw=1, ls="--")
    _boxes(axes[2], _by_planner(rows, "path_ratio"), "robot / person path length", "ratio")
    axes[2].axhline(1.25, color="tab:red", lw=1, ls="--")
    return _png(fig)


def _plan_times_png(rows: list[dict[str, Any]]) -> bytes:
    plt = _pyplot()
    fig, ax = plt.subplots(1, 1, figsize=(max(5.0, _panel_width(len(_by_planner(rows, "plan_ms_p50")))), 4.8))
    _boxes(ax, _by_planner(rows, "plan_ms_p50"), "plan time per step (episode medians)", "ms (wall clock)")
    return _png(fig)
