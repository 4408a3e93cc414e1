"""The `twin` command as a user runs it: outputs, exit statuses, and nothing written on bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from tests.helpers import REPO, write_people, write_scenario

SHORT = """\
version: 1
name: short
timeout_s: 2
goal: {x: 5.0, y: 0.0}
"""


def _twin(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    full_env = {k: v for k, v in os.environ.items() if k != "TWIN_DATA"}
    full_env.update(env or {})
    return subprocess.run(
        [sys.executable, "-m", "twin.cli", *args], capture_output=True, text=True, cwd=REPO, env=full_env, timeout=300
    )


def test_run_writes_metrics_and_resolved_scenario(tmp_path: Path) -> None:
    path = write_scenario(tmp_path, SHORT)
    out = tmp_path / "out"
    r = _twin("run", str(path), "--out", str(out), "--seed", "5")
    assert r.returncode == 0, r.stderr
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["termination"] == "timeout" and metrics["steps"] == 21
    resolved = yaml.safe_load((out / "scenario.resolved.yaml").read_text())
    assert resolved["seed"] == 5  # the override is what ran
    assert resolved["lidar"]["beams"] == 800  # defaults filled in
    assert len(resolved["sha256"]) == 64
    files = {p.name for p in out.iterdir()}
    assert {"metrics.json", "scenario.resolved.yaml"} <= files
    assert not [f for f in files if f.startswith(".") or f.endswith(".tmp")]  # no temporary files left
    assert "termination" in r.stdout and "sim s" in r.stderr  # table on stdout, progress bar on stderr


def test_bad_scenario_exits_2_and_writes_nothing(tmp_path: Path) -> None:
    path = write_scenario(tmp_path, SHORT + "goall: 1\n")
    out = tmp_path / "out"
    r = _twin("run", str(path), "--out", str(out))
    assert r.returncode == 2
    assert f"{path}:5:1: goall: unknown field" in r.stderr
    assert not out.exists()


def test_unknown_planner_names_the_line_and_the_choices(tmp_path: Path) -> None:
    path = write_scenario(tmp_path, SHORT + "planner: {name: dwb}\n")
    out = tmp_path / "out"
    r = _twin("run", str(path), "--out", str(out))
    assert r.returncode == 2
    assert f"{path}:5:" in r.stderr and "planner.name" in r.stderr and "dwa" in r.stderr
    assert not out.exists()


def test_bad_planner_parameter_is_an_input_error(tmp_path: Path) -> None:
    path = write_scenario(tmp_path, SHORT + "planner: {name: dwa, params: {no_such_param: 1}}\n")
    r = _twin("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert "planner.params" in r.stderr and "no_such_param" in r.stderr


def test_unreadable_model_weights_are_an_input_error(tmp_path: Path) -> None:
    junk = tmp_path / "nar.pt"
    junk.write_bytes(b"not torch")
    path = write_scenario(
        tmp_path, SHORT + f"planner: {{name: mppi-nar, params: {{predictor_params: {{weights: {junk}}}}}}}\n"
    )
    r = _twin("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 2, r.stderr
    assert "planner.params" in r.stderr and f"weights: {junk}: not a readable" in r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_dataset_scenario_without_data_dir_says_how_to_set_it(tmp_path: Path) -> None:
    r = _twin("run", str(REPO / "scenarios" / "univ_students003.yaml"), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert "--data-dir" in r.stderr and "TWIN_DATA" in r.stderr
    assert not (tmp_path / "out").exists()


def test_malformed_people_file_names_file_and_line(tmp_path: Path) -> None:
    write_people(tmp_path, [(0, 1, 0.0, 1.0), (10, 1, 0.5, 1.0)])
    with (tmp_path / "people.txt").open("a") as f:
        f.write("20.0\t1.0\tnan\t1.0\n")
    path = write_scenario(tmp_path, SHORT + "people: {file: people.txt}\n")
    r = _twin("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert f"{tmp_path / 'people.txt'}:3:" in r.stderr
    assert not (tmp_path / "out").exists()


def test_check_and_planners_commands(tmp_path: Path) -> None:
    r = _twin("check", *[str(p) for p in sorted((REPO / "scenarios").glob("*.yaml"))])
    assert r.returncode == 0 and r.stdout.count(": ok") >= 3
    bad = write_scenario(tmp_path, SHORT.replace("timeout_s: 2", "timeout_s: no"))
    r = _twin("check", str(bad))
    assert r.returncode == 2 and f"{bad}:3:12: timeout_s" in r.stderr
    r = _twin("planners")
    assert r.returncode == 0 and "dwa" in r.stdout.split()


def test_timeout_between_control_steps_is_refused(tmp_path: Path) -> None:
    path = write_scenario(tmp_path, SHORT.replace("timeout_s: 2", "timeout_s: 2.05"))
    r = _twin("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    assert f"{path}:3:12: timeout_s: 2.05 s is not a whole number of control periods" in r.stderr
    assert "use 2 or 2.1" in r.stderr
    assert not (tmp_path / "out").exists()


def test_bad_out_is_refused_before_the_episode_is_built(tmp_path: Path) -> None:
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    # a people file that does not exist: reaching Episode.build would be a different error
    path = write_scenario(tmp_path, SHORT + "people: {file: missing.txt}\n")
    for out, says in ((a_file, "is a file, not a folder"), (a_file / "sub", f"cannot create it, {a_file} is a file")):
        r = _twin("run", str(path), "--out", str(out))
        assert r.returncode == 2, r.stderr
        assert f"error: --out {out}: {says}" in r.stderr and "Traceback" not in r.stderr
    (tmp_path / "out" / "metrics.json").mkdir(parents=True)
    r = _twin("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "metrics.json is a folder" in r.stderr
    assert a_file.read_text() == "x"


def test_unwritable_out_is_refused(tmp_path: Path, monkeypatch, capsys) -> None:
    # as root every folder is writable: os.access is made to say what it says for other users
    from twin import cli

    monkeypatch.setenv("MUJOCO_GL", "egl")  # a run sets it to "disable" for its process
    path = write_scenario(tmp_path, SHORT)
    locked = tmp_path / "locked"
    locked.mkdir()
    monkeypatch.setattr(cli.os, "access", lambda p, mode: Path(p) != locked)
    assert cli.main(["run", str(path), "--out", str(locked / "out"), "--no-progress"]) == 2
    assert f"--out {locked / 'out'}: {locked} is not writable" in capsys.readouterr().err
    assert not (locked / "out").exists()
    assert cli.main(["render", str(tmp_path / "run.mcap"), "-o", str(locked / "v.mp4")]) == 2
    assert f"-o {locked / 'v.mp4'}: {locked} is not writable" in capsys.readouterr().err


def test_render_to_a_folder_or_under_a_file_is_refused(tmp_path: Path) -> None:
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    for out, says in (
        (tmp_path, "is a directory"),
        (a_file / "v.mp4", f"cannot create its folder, {a_file} is a file"),
    ):
        r = _twin("render", str(tmp_path / "no.mcap"), "-o", str(out))
        assert r.returncode == 2 and f"error: -o {out}: {says}" in r.stderr, r.stderr


def test_far_goal_with_an_obstacle_names_the_goal(tmp_path: Path) -> None:
    path = write_scenario(
        tmp_path,
        SHORT.replace("{x: 5.0, y: 0.0}", "{x: 1000.0, y: 1000.0}")
        + "obstacles:\n  - {type: cylinder, center: [1.5, -0.9], radius_m: 0.25}\n",
    )
    r = _twin("run", str(path), "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert f"{path}:4:7: goal: the static map" in r.stderr and "goal at (1000, 1000) is far" in r.stderr


def test_seed_override_meets_the_schema_bound(tmp_path: Path) -> None:
    path = write_scenario(tmp_path, SHORT)
    for seed in (str(2**63), "-1"):
        r = _twin("run", str(path), "--out", str(tmp_path / "out"), "--seed", seed)
        assert r.returncode == 2 and "error: --seed: seed: Input should be" in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_planner_override(tmp_path: Path) -> None:
    # the file's planner drives 0.5 m/s; --planner constant runs the planner's default (0, 0) instead
    path = write_scenario(tmp_path, SHORT + "planner: {name: constant, params: {v_mps: 0.5}}\n")
    out = tmp_path / "out"
    r = _twin("run", str(path), "--out", str(out), "--planner", "constant", "--no-log", "--no-progress")
    assert r.returncode == 0, r.stderr
    resolved = yaml.safe_load((out / "scenario.resolved.yaml").read_text())
    assert resolved["planner"] == {"name": "constant", "params": {}}
    assert json.loads((out / "metrics.json").read_text())["path_length_m"] < 1e-3
    r = _twin("run", str(path), "--out", str(tmp_path / "out2"), "--planner", "dwb")
    assert r.returncode == 2 and "error: --planner: planner.name" in r.stderr and "dwa" in r.stderr


def test_people_checks_against_the_file(tmp_path: Path) -> None:
    # ped 1 walks for 10 frames = 1 step of 0.4 s: the recording is 0.4 s long
    write_people(tmp_path, [(0, 1, 3.0, 1.0), (10, 1, 3.5, 1.0)])
    for extra, says in (
        ("start_s: 5.0", "people.start_s: 5 s is past the end of people.txt (0.4 s"),
        ("exclude_ids: [1, 7]", "people.exclude_ids: [7] are not pedestrian ids of people.txt"),
    ):
        path = write_scenario(tmp_path, SHORT + f"people: {{file: people.txt, {extra}}}\n")
        for command in (("run", str(path), "--out", str(tmp_path / "out")), ("check", str(path))):
            r = _twin(*command)
            assert r.returncode == 2, r.stderr
            assert f"{path}:5:" in r.stderr and says in r.stderr, r.stderr
    assert not (tmp_path / "out").exists()


def test_check_finds_what_run_would_refuse(tmp_path: Path) -> None:
    # a typo'd goal sizes the static map at 1006 m x 1006 m; a weights file that is not there
    far = SHORT.replace("goal: {x: 5.0, y: 0.0}", "goal: {x: 1000.0, y: 1000.0}")
    assert far != SHORT
    far += "obstacles:\n  - {type: cylinder, center: [3.0, 0.0], radius_m: 0.5}\n"
    weights = SHORT + "planner: {name: mppi-nar, params: {predictor_params: {weights: nowhere.pt}}}\n"
    for text, says in (
        (far, "goal: the static map over robot.start, goal and the obstacles would span"),
        (weights, "planner.params.predictor_params.weights: nar: weights: no file at 'nowhere.pt'"),
    ):
        path = write_scenario(tmp_path, text)
        r = _twin("check", str(path))
        assert r.returncode == 2 and says in r.stderr, r.stderr


def test_data_dir_that_is_a_file(tmp_path: Path) -> None:
    path = write_scenario(tmp_path, SHORT + "people: {dataset: univ/test/students003.txt}\n")
    r = _twin("run", str(path), "--out", str(tmp_path / "out"), "--data-dir", str(path))
    assert r.returncode == 2 and f"data directory {path} is not a directory" in r.stderr


def test_no_log_run_removes_a_dead_runs_log_temp(tmp_path: Path) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    out = tmp_path / "out"
    out.mkdir()
    stale = [out / f".{name}.{int(dead.stdout)}.tmp" for name in ("run.mcap", "video.mp4", "metrics.json")]
    for p in stale:
        p.write_bytes(b"partial")
    r = _twin("run", str(write_scenario(tmp_path, SHORT)), "--out", str(out), "--no-log", "--no-progress")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["metrics.json", "scenario.resolved.yaml"]


def test_reported_times_are_whole_periods(tmp_path: Path) -> None:
    # timeout 7.1 s = 71 periods of 0.1 s; 71 * 0.1 is 7.1000000000000005 in floating point
    path = write_scenario(tmp_path, SHORT.replace("timeout_s: 2", "timeout_s: 7.1"))
    out = tmp_path / "out"
    r = _twin("run", str(path), "--out", str(out), "--no-log", "--no-progress", "--planner", "constant")
    assert r.returncode == 0, r.stderr
    text = (out / "metrics.json").read_text()
    assert json.loads(text)["sim_time_s"] == 7.1 and "7.1000000000000005" not in text


def test_outputs_dir_is_relative_to_the_scenario_file(tmp_path: Path) -> None:
    (tmp_path / "sc").mkdir()
    path = write_scenario(tmp_path / "sc", SHORT + "outputs: {dir: results}\n")
    r = _twin("run", str(path), "--no-log", "--no-progress", "--planner", "constant")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "sc" / "results" / "metrics.json").is_file()


def test_schema_into_a_closed_pipe_has_no_traceback() -> None:
    # `twin schema | head`: here the reader is gone before the first write, so that write fails for sure
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        r = subprocess.run(
            [sys.executable, "-m", "twin.cli", "schema"],
            stdout=write_end,
            stderr=subprocess.PIPE,
            text=True,
            cwd=REPO,
            timeout=60,
        )
    finally:
        os.close(write_end)
    assert r.returncode == 1 and r.stderr == "", r.stderr


@pytest.mark.parametrize(("given", "expected"), [(None, "1"), ("3", "3")])
def test_the_cli_runs_numpys_blas_on_one_thread_unless_told(given: str | None, expected: str) -> None:
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    code = "import os, twin.cli, numpy; print(os.environ['OPENBLAS_NUM_THREADS'])"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.strip() == expected
