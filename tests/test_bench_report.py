"""`twin bench report` renders Table 1, the summary and the plots from a small hand-made results file."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from twin import cli
from twin.bench import paper, runner


def _row(
    planner: str, i: int, success: bool, coll: bool, ratio: float, file: str = "univ/test/students001.txt"
) -> dict:
    return {
        "file": file, "planner": planner, "params_sha256": "0" * 64, "params": {}, "status": "ok", "window": i,
        "rep": 0, "bench_version": runner.BENCH_VERSION,
        "success": success, "success_03": success, "coll21_instants": coll, "coll31_instants": coll,
        "coll21_steps": coll, "coll31_steps": coll, "timeout": not success and not coll, "fb": ratio > 1.25,
        "person_contact": False, "path_ratio": ratio, "time_to_goal_05_s": 20.0 + i if success else None,
        "min_dist_instants_m": 0.1 if coll else 0.5 + 0.01 * i, "plan_ms_p50": 3.0 + 0.1 * i,
    }  # fmt: skip


def test_the_report_is_table_1_beside_the_paper(tmp_path: Path, capsys) -> None:
    # mppi-nar: 8 of 10 episodes succeed, 1 collides, 1 times out; path ratios 1.0 .. 1.3 (one FB)
    rows = [_row("mppi-nar", i, i < 8, i == 8, 1.0 + 0.03 * i + (0.03 if i == 9 else 0)) for i in range(10)]
    for i, r in enumerate(rows):  # forecast errors 0.1 .. 1.0 m, the collided episode's 0.9 m
        r.update(pred_ade_m=0.1 * (i + 1), pred_fde_m=0.2 * (i + 1))
    results = tmp_path / "results.jsonl"
    results.write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert cli.main(["bench", "report", str(results), "--out", str(tmp_path / "report")]) == 0
    table = (tmp_path / "report" / "table.md").read_text()
    ours, theirs, _ = [line for line in table.splitlines() if line.startswith(("| mppi-nar", "| *paper*"))]
    # Wilson 95 % for 8/10: (0.8 + 1.96^2/20 -+ 1.96 sqrt(0.16/10 + 1.96^2/400)) / (1 + 1.96^2/10) = 0.490, 0.943
    assert "| 80.0 [49.0–94.3] |" in ours
    # 1/10: 0.018, 0.404; 1 FB (ratio 1.3 > 1.25); maxFB 130 %; median of 3.0 .. 3.9 ms is 3.45
    assert "| 10.0 [1.8–40.4] |" in ours and "| 130 | 3.5 |" in ours
    # no contact in any episode: success without contact is success; nobody can knock the robot over
    assert ours.endswith("| 130 | 3.5 | 80.0 [49.0–94.3] | – | 10 |")
    assert theirs == "| *paper* | 89.4 | 10.4 | 39.5 | 0.2 | 0.9 | 144 | 15.8 | – | – | 412 x 10 |"
    assert paper.row("mppi-nar")["success"] == 89.4 and paper.row("constant") is None
    # means: ADE 5.5 / 10, FDE 11 / 10, collided 0.9, the others (5.5 - 0.9) / 9
    assert "| mppi-nar | 0.550 | 1.100 | 0.900 | 0.511 | 10 of 10 |" in table
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    (entry,) = summary.values()
    assert entry["success"]["k"] == 8 and entry["success"]["n"] == 10 and entry["timeout"]["k"] == 1
    for name in ("rates.png", "distributions.png", "plan_times.png"):
        image = np.asarray(Image.open(tmp_path / "report" / name).convert("RGB"))
        assert image.shape[0] > 200 and image.shape[1] > 300 and image.std() > 10  # drawn, not blank


def test_tune_rows_are_labelled_and_have_no_paper_row(tmp_path: Path) -> None:
    # the paper ran the test windows only: its row goes under test rows, never under tuning rows
    rows = [_row("mppi-nar", i, True, False, 1.0) for i in range(3)]
    rows += [_row("mppi-nar", i, i < 1, False, 1.0, file="zara1/test/crowds_zara01.txt") for i in range(2)]
    results = tmp_path / "results.jsonl"
    results.write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert cli.main(["bench", "report", str(results), "--out", str(tmp_path / "report")]) == 0
    lines = [line for line in (tmp_path / "report" / "table.md").read_text().splitlines() if line.startswith("| ")]
    assert [line.split(" | ")[0] for line in lines[1:]] == ["| mppi-nar", "| *paper*", "| mppi-nar (tune windows)"]
    assert "| 50.0 [" in lines[3] and lines[3].endswith("| 2 |")  # 1 of 2 succeeded, 2 episodes
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert sorted((e["split"], e["ran"]) for e in summary.values()) == [("test", 3), ("tune", 2)]


def test_tangible_rows_are_a_line_of_their_own_with_contact_and_knock_overs(tmp_path: Path) -> None:
    # the same planner, windows and parameters, once with intangible and once with tangible people, in
    # one results file: two lines, never pooled; the paper's row only beside the intangible one
    rows = [_row("mppi-nar", i, True, False, 1.0) for i in range(4)]
    tangible = [_row("mppi-nar", i, i < 3, False, 1.0) for i in range(4)]
    for i, r in enumerate(tangible):
        r.update(tangible=True, person_contact=i == 1, tipped_over=i == 3)
    results = tmp_path / "results.jsonl"
    results.write_text("".join(json.dumps(r) + "\n" for r in rows + tangible))
    assert cli.main(["bench", "report", str(results), "--out", str(tmp_path / "report")]) == 0
    lines = [line for line in (tmp_path / "report" / "table.md").read_text().splitlines() if line.startswith("| ")]
    names = [line.split(" | ")[0] for line in lines[1:]]
    assert names == ["| mppi-nar", "| *paper*", "| mppi-nar, tangible people"]
    # tangible: 3 of 4 succeed, 1 of them touched someone: 2 of 4 without contact; 1 of 4 knocked over
    # Wilson 95 % for 2/4: 0.5 -+ 1.96 sqrt(0.0625 + 0.0600) / 1.9604 = 0.150, 0.850; for 1/4: 0.046, 0.699
    assert lines[3].startswith("| mppi-nar, tangible people | 75.0 [")
    assert lines[3].endswith("| 50.0 [15.0–85.0] | 25.0 [4.6–69.9] | 4 |")
    assert lines[1].endswith("| 100.0 [51.0–100.0] | – | 4 |")
    summary = json.loads((tmp_path / "report" / "summary.json").read_text())
    assert sorted((e["tangible"], e["ran"]) for e in summary.values()) == [(False, 4), (True, 4)]


def test_a_missing_or_empty_results_file_exits_2(tmp_path: Path, capsys) -> None:
    assert cli.main(["bench", "report", str(tmp_path / "none.jsonl")]) == 2
    assert "no such results file" in capsys.readouterr().err
    (tmp_path / "empty.jsonl").write_text("")
    assert cli.main(["bench", "report", str(tmp_path / "empty.jsonl")]) == 2
    assert "holds no finished episode" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.jsonl"]


def test_the_worst_are_failures_first_then_the_closest_calls() -> None:
    from twin.bench import videos

    rows = [
        _row("mppi", 0, True, False, 1.0) | {"min_dist_instants_m": 0.25},
        _row("mppi", 1, False, True, 1.0) | {"min_dist_instants_m": 0.15},  # collided
        _row("mppi", 2, False, False, 1.0) | {"min_dist_instants_m": 0.40},  # timed out
        _row("mppi", 3, True, False, 1.0) | {"min_dist_instants_m": 0.22},
        _row("dwa", 4, True, False, 1.0) | {"status": "cannot_start"},  # never started: not a video
    ]
    assert [r["window"] for r in videos.worst(rows, 3)] == [1, 2, 3]
    assert videos.worst(rows, 0) == []
    # the same planner with tangible people is a table line of its own, so it has worst episodes of its own
    felt = _row("mppi", 0, True, False, 1.0) | {"tangible": True, "start_frame": 0}
    assert [r.get("tangible", False) for r in videos.worst([*rows, felt], 1)] == [False, True]
    plain = _row("mppi", 0, True, False, 1.0) | {"start_frame": 0}
    assert videos.name_of(felt) == videos.name_of(plain).replace("00000000_", "00000000_tangible_")


def test_video_worst_reruns_the_episode_and_renders_it(tmp_path: Path) -> None:
    import os
    import subprocess
    import sys

    import imageio.v3 as iio

    from tests.helpers import require_data_dir
    from twin.bench import runner, videos, windows

    d = require_data_dir()
    (job,) = runner.jobs(
        windows.univ_windows(d)[:1], [("constant", {"v_mps": 0.3, "w_radps": 0.0})], seed=0, reps=1, timeout_s=2.0
    )
    row = runner.run_job(job, d)
    results = tmp_path / "results.jsonl"
    results.write_text(json.dumps(row) + "\n")
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    argv = ["bench", "report", str(results), "--video-worst", "1", "--data-dir", str(d), "--out", str(tmp_path / "r")]
    r = subprocess.run([sys.executable, "-m", "twin.cli", *argv], capture_output=True, text=True, env=env)
    if r.returncode == 2 and "OpenGL" in r.stderr:
        pytest.skip(f"no OpenGL backend here: {r.stderr.strip()}")
    assert r.returncode == 0, r.stderr
    assert "differs from its row" not in r.stderr  # the re-run is the benched episode
    video = tmp_path / "r" / "videos" / f"{videos.name_of(row)}.mp4"
    frames = iio.imread(video, index=None)
    assert frames.shape == (41, 480, 640, 3)  # floor(2.0 s x 20 fps) + 1 frames


def test_the_papers_rows_are_keyed_by_the_twins_planner_names_where_it_has_them() -> None:
    # a paper row under its own spelling would never be found for the twin's planner of that name
    from planner import registry

    names = set(registry.names())
    for key in paper.TABLE_1:
        assert key in names or key.lower() not in names, key
    assert paper.row("mppi-nar-nsi")["success"] == 88.5 and paper.row("cem-hybrid-st")["coll21"] == 9.3
    assert paper.row("mppi-nar-st")["success"] == 82.9 and paper.row("cem-hybrid-l")["success"] == 87.0


def test_the_rates_plot_asks_for_the_papers_marks_beside_intangible_test_lines_only(monkeypatch) -> None:
    from twin.bench import report, summary

    rows = [_row("mppi-nar", i, True, False, 1.0) | {"tangible": True, "tipped_over": False} for i in range(3)]
    asked: list[str] = []
    monkeypatch.setattr(report.paper, "row", lambda name: asked.append(name))
    report._rates_png(summary.summarize(rows), compare=True)
    assert asked == []
    report._rates_png(summary.summarize([_row("mppi-nar", i, True, False, 1.0) for i in range(3)]), compare=True)
    assert asked and set(asked) == {"mppi-nar"}
