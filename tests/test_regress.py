"""The regression suite: goldens pass in the exact lane, the comparator catches what it must."""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.helpers import REPO, data_dir, write_scenario
from twin import regress

SUITE = REPO / "scenarios" / "regression"
GOLDEN = REPO / "tests" / "golden"


def test_suite_has_the_promised_scenarios() -> None:
    names = {p.stem for p in SUITE.glob("*.yaml")}
    assert {
        "straight_drive",
        "turn_in_place",
        "wall_approach",
        "crossing_crowd",
        "univ_window",
        "mppi_crossing",
        "mppi_nar_crossing",
    } <= names
    for name in names:
        assert (GOLDEN / f"{name}.json").is_file(), f"no golden for {name}"


def test_suite_passes_against_goldens() -> None:
    lines: list[str] = []
    status = regress.run_suite(SUITE, GOLDEN, data_dir(), False, REPO, say=lines.append)
    report = "\n".join(lines)
    assert status == 0, report
    classes = [c["fingerprint"] for c in regress.load_golden(GOLDEN / "straight_drive.json")["classes"]]
    if regress.fingerprint() in classes:
        assert report.count("exact lane") == sum(1 for line in lines if line.startswith("PASS")), report


def _regress(suite: Path, env: dict[str, str]) -> subprocess.CompletedProcess:
    """`twin regress SUITE` against the goldens in a fresh process with `env`."""
    return subprocess.run(
        [sys.executable, "-m", "twin.cli", "regress", str(suite), "--golden-dir", str(GOLDEN)],
        capture_output=True,
        text=True,
        env=env,
        cwd=REPO,
        timeout=300,
    )


@pytest.mark.parametrize("threads,hashseed", [("1", "0"), ("2", "12345")])
def test_planner_free_scenarios_are_bit_identical_across_processes(tmp_path: Path, threads: str, hashseed: str) -> None:
    # fresh processes, different PYTHONHASHSEED, 1 or 2 BLAS/torch threads: the same state stream
    suite = tmp_path / "suite"
    suite.mkdir()
    for name in ("straight_drive", "turn_in_place"):
        shutil.copy(SUITE / f"{name}.yaml", suite)
    env = {
        **os.environ,
        "OMP_NUM_THREADS": threads,
        "MKL_NUM_THREADS": threads,
        "OPENBLAS_NUM_THREADS": threads,
        "PYTHONHASHSEED": hashseed,
    }
    r = _regress(suite, env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.count("PASS") == 2


@pytest.mark.parametrize("threads", ["1", "2"])
def test_mppi_scenario_is_bit_identical_whatever_torch_threads(tmp_path: Path, threads: str) -> None:
    # MPPI plans on one intra-op thread (its `threads` parameter) and restores torch's setting after,
    # so a fresh process with 1 or 2 torch threads gives the golden's exact state stream
    suite = tmp_path / "suite"
    suite.mkdir()
    (tmp_path / "crowds").symlink_to(REPO / "scenarios" / "crowds")  # its people file: ../crowds/crossing.txt
    shutil.copy(SUITE / "mppi_crossing.yaml", suite)
    env = {**os.environ, "OMP_NUM_THREADS": threads, "MKL_NUM_THREADS": threads, "PYTHONHASHSEED": "7"}
    r = _regress(suite, env)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "PASS mppi_crossing [exact lane" in r.stdout or "tolerance lane" in r.stdout, r.stdout


def test_fingerprint_flags_tell_avx512_generations_apart() -> None:
    # two AVX-512 machines whose numpy picks different kernels (AVX512_SKX vs AVX512_ICL) must be two
    # classes; flags that do not touch floating point (aes, sha_ni) must not split classes
    skx = "processor\t: 0\nflags\t\t: fpu sse4_2 avx avx2 fma aes avx512f avx512dq avx512bw avx512vl\n"
    icl = skx.replace("avx512vl", "avx512vl avx512_vbmi2 avx512_bitalg sha_ni")
    assert regress.fp_flags(skx) == ["avx", "avx2", "avx512bw", "avx512dq", "avx512f", "avx512vl", "fma", "sse4_2"]
    assert regress.fp_flags(icl) == sorted(regress.fp_flags(skx) + ["avx512_bitalg", "avx512_vbmi2"])
    assert regress.fp_flags("Features\t: fp asimd asimdhp sve crc32\n") == ["asimd", "asimdhp", "sve"]
    assert regress.fp_flags("model name\t: no flags line\n") == []


@pytest.fixture(scope="module")
def straight() -> dict:
    return regress.run(SUITE / "straight_drive.yaml", None)


def _moved(result: dict, **fingerprint) -> dict:
    """The result as if run on a machine whose fingerprint differs in the given entries."""
    moved = copy.deepcopy(result)
    moved["fingerprint"].update(fingerprint)
    return moved


def _other_machine(result: dict) -> dict:
    """A golden blessed only on another machine class."""
    return regress.with_class(None, _moved(result, cpu_fp_flags=["made-up-flag"]))


def test_exact_lane_reports_first_step_and_field(straight: dict) -> None:
    new = copy.deepcopy(straight)
    new["trace"]["y"][37] += 1e-12
    new["state_sha256"] = "0" * 64
    c = regress.compare(regress.with_class(None, straight), new)
    assert c.lane == "exact" and not c.passed
    assert any("step 37" in p and "field y" in p and "tolerance 0.0" in p for p in c.problems), c.problems


@pytest.mark.parametrize("field,tolerance", [("x", "pose_m"), ("yaw", "yaw_rad"), ("v_cmd", "command")])
def test_tolerance_lane_fails_at_10x_and_passes_at_a_tenth(straight: dict, field: str, tolerance: str) -> None:
    golden = _other_machine(straight)
    tol = regress.TOLERANCES[tolerance]
    for scale, passes in ((10.0, False), (0.1, True)):
        new = copy.deepcopy(straight)
        new["trace"][field] = [v + scale * tol for v in new["trace"][field]]
        c = regress.compare(golden, new)
        assert c.lane == "tolerance" and "cpu_fp_flags" in c.why
        assert c.passed == passes, c.problems
        if not passes:
            assert any(f"step 0 (t = 0.000 s) field {field}" in p for p in c.problems), c.problems


def test_comparator_catches_nan_missing_extra_and_shifted_time(straight: dict) -> None:
    golden = _other_machine(straight)
    nan = copy.deepcopy(straight)
    nan["trace"]["x"][10] = float("nan")
    assert any("step 10" in p and "nan" in p for p in regress.compare(golden, nan).problems)
    missing = copy.deepcopy(straight)
    del missing["metrics"]["path_length_m"]
    assert any("missing ['path_length_m']" in p for p in regress.compare(golden, missing).problems)
    extra = copy.deepcopy(straight)
    extra["metrics"]["new_metric"] = 1.0
    assert any("extra ['new_metric']" in p for p in regress.compare(golden, extra).problems)
    shifted = copy.deepcopy(straight)
    shifted["trace"]["t_s"] = [t + 0.1 for t in shifted["trace"]["t_s"]]
    assert any("field t_s" in p for p in regress.compare(golden, shifted).problems)
    nan_metric = copy.deepcopy(straight)
    nan_metric["metrics"]["path_length_m"] = float("nan")
    assert any("metric path_length_m" in p for p in regress.compare(golden, nan_metric).problems)
    assert regress.compare(golden, copy.deepcopy(straight)).passed


def test_bless_refuses_a_failed_run_and_the_batch_goes_on(tmp_path: Path) -> None:
    suite = tmp_path / "suite"
    suite.mkdir()
    shutil.copy(SUITE / "turn_in_place.yaml", suite)
    write_scenario(
        suite,
        """
        version: 1
        name: broken
        timeout_s: 2
        goal: {x: 3.0, y: 0.0}
        obstacles:
          - {type: box, center: [0.0, 0.0], size: [1.0, 1.0]}
    """,
        name="broken",
    )
    golden_dir = tmp_path / "golden"
    lines: list[str] = []
    assert regress.run_suite(suite, golden_dir, None, True, REPO, say=lines.append) == 1
    assert any(line.startswith("FAIL broken") and "refusing to bless" in line for line in lines), lines
    assert any(line.startswith("BLESSED turn_in_place") for line in lines), lines
    assert not (golden_dir / "broken.json").exists()
    blessed = json.loads((golden_dir / "turn_in_place.json").read_text())
    assert blessed["format"] == 2 and len(blessed["classes"]) == 1
    assert {"fingerprint", "git", "versions", "date"} <= set(blessed["classes"][0]["provenance"])
    # comparing now: broken has no golden (a clear failure), turn_in_place passes
    lines.clear()
    assert regress.run_suite(suite, golden_dir, None, False, REPO, say=lines.append) == 1
    assert any(line.startswith("PASS turn_in_place") for line in lines), lines
    assert any("broken" in line and "physics_error" in line or "no golden" in line for line in lines), lines


def test_a_bless_run_stamps_every_golden_with_the_checkout_as_it_began(tmp_path: Path, monkeypatch) -> None:
    # writing the first golden into a checkout dirties it: the provenance is read once, before
    suite = tmp_path / "suite"
    suite.mkdir()
    for name in ("straight_drive.yaml", "turn_in_place.yaml"):
        shutil.copy(SUITE / name, suite)
    states = iter(["abc123", "abc123-dirty"])
    monkeypatch.setattr(regress.provenance, "provenance", lambda repo: {"git_revision": next(states), "versions": {}})
    assert regress.run_suite(suite, tmp_path / "golden", None, True, REPO, say=lambda line: None) == 0
    stamps = [json.loads((tmp_path / "golden" / f"{n}.json").read_text()) for n in ("straight_drive", "turn_in_place")]
    assert [g["classes"][0]["provenance"]["git"] for g in stamps] == ["abc123", "abc123"]


def test_bless_adds_a_class_beside_the_others_and_never_drops_one(tmp_path: Path, straight: dict) -> None:
    path = tmp_path / "straight_drive.json"
    regress.bless(straight, path, REPO)
    first = json.loads(path.read_text())["classes"]
    assert len(first) == 1 and first[0]["fingerprint"] == straight["fingerprint"]
    avx2 = _moved(straight, cpu_fp_flags=["avx", "avx2", "fma", "sse4_2"])
    avx2["trace"]["x"] = [v + 1e-9 for v in avx2["trace"]["x"]]  # what another CPU's kernels may give
    avx2["state_sha256"] = "1" * 64
    regress.bless(avx2, path, REPO)
    golden = regress.load_golden(path)
    assert [c["fingerprint"] for c in golden["classes"]] == [straight["fingerprint"], avx2["fingerprint"]]
    assert golden["classes"][0] == first[0]  # the first class untouched, provenance included
    assert golden["classes"][1]["state_sha256"] == "1" * 64
    # re-blessing a class replaces that class only, in its place
    again = copy.deepcopy(straight)
    again["state_sha256"] = "2" * 64
    regress.bless(again, path, REPO)
    golden = regress.load_golden(path)
    assert [c["state_sha256"] for c in golden["classes"]] == ["2" * 64, "1" * 64]


def test_exact_lane_runs_on_every_blessed_class(straight: dict) -> None:
    avx2 = _moved(straight, cpu_fp_flags=["avx", "avx2", "fma", "sse4_2"])
    avx2["state_sha256"] = "1" * 64
    golden = regress.with_class(regress.with_class(None, avx2), straight)  # this machine blessed second
    c = regress.compare(golden, copy.deepcopy(straight))
    assert c.lane == "exact" and c.passed and "class 2 of 2" in c.why, c
    c = regress.compare(golden, copy.deepcopy(avx2))
    assert c.lane == "exact" and c.passed and "class 1 of 2" in c.why, c
    wrong = copy.deepcopy(avx2)
    wrong["state_sha256"] = straight["state_sha256"]  # the other class's stream is not good enough
    assert regress.compare(golden, wrong).lane == "exact" and not regress.compare(golden, wrong).passed


def test_tolerance_lane_against_the_closest_class_otherwise(straight: dict) -> None:
    a = _moved(straight, cpu_fp_flags=["avx2"], numpy="0.0")  # two entries away from `new`
    b = _moved(straight, cpu_fp_flags=["neon"])  # one entry away
    new = _moved(straight, cpu_fp_flags=["sse4_2"])
    c = regress.compare(regress.with_class(regress.with_class(None, a), b), new)
    assert c.lane == "tolerance" and c.passed and "compared with class 2" in c.why and "none of the 2" in c.why, c
    assert "cpu_fp_flags: ['neon'] -> ['sse4_2']" in c.why and "numpy" not in c.why
    # equally close: the first blessed
    b2 = _moved(straight, cpu_fp_flags=["asimd"])
    c = regress.compare(regress.with_class(regress.with_class(None, b), b2), new)
    assert c.lane == "tolerance" and "compared with class 1" in c.why, c


def test_format_1_goldens_are_read_whole(straight: dict, tmp_path: Path) -> None:
    old = {"format": 1, "provenance": {"git": "abc"}, **straight}
    path = tmp_path / "old.json"
    path.write_text(json.dumps(old))
    golden = regress.load_golden(path)
    assert golden["format"] == 2 and golden["scenario"] == straight["scenario"]
    assert golden["classes"] == [{k: v for k, v in old.items() if k not in ("format", "scenario")}]
    regress.bless(_moved(straight, machine="arm64"), path, REPO)  # an upgrade by --bless keeps the old class
    assert [c["fingerprint"]["machine"] for c in regress.load_golden(path)["classes"]] == ["x86_64", "arm64"]


def test_a_golden_that_cannot_be_read_is_not_overwritten(straight: dict, tmp_path: Path) -> None:
    path = tmp_path / "straight_drive.json"
    path.write_text("{ not json")
    with pytest.raises(regress.GoldenError, match="not valid JSON"):
        regress.bless(straight, path, REPO)
    assert path.read_text() == "{ not json"
