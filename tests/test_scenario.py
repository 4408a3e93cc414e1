"""Scenario files: every shipped file validates; malformed files fail with file:line:column and field."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from twin import scenario

REPO = Path(__file__).resolve().parent.parent
GOOD = """\
version: 1
name: ok
timeout_s: 10
goal: {x: 1.0, y: 2.0}
"""

# (name, file text, substrings the single error line must contain). Line:column are 1-based and
# were read off the texts by hand.
BAD = [
    ("unknown_key", GOOD + "goall: 3\n", ["5:1", "goall", "unknown field"]),
    ("duplicate_key", GOOD + "seed: 1\nseed: 2\n", ["6:1", "duplicate key 'seed'", "line 5"]),
    ("missing_goal", "version: 1\nname: x\ntimeout_s: 10\n", ["1:1", "goal", "required field is missing"]),
    ("yes_is_not_bool", GOOD + "people: {file: a.txt, tangible: no}\n", ["5:33", "people.tangible", "valid boolean"]),
    ("string_number", GOOD.replace("x: 1.0", 'x: "1.0"'), ["4:11", "goal.x", "valid number"]),
    ("infinite", GOOD.replace("timeout_s: 10", "timeout_s: .inf"), ["3:12", "non-finite"]),
    ("nan", GOOD.replace("y: 2.0", "y: .nan"), ["4:19", "non-finite"]),
    ("negative_timeout", GOOD.replace("timeout_s: 10", "timeout_s: -1"), ["3:12", "timeout_s", "greater than 0"]),
    (
        "bad_ratio",
        GOOD + "physics: {timestep_s: 0.002, control_period_s: 0.105}\n",
        ["5:10", "physics", "not an integer", "0.104"],
    ),
    ("bad_version", GOOD.replace("version: 1", "version: 2"), ["1:10", "version"]),
    (
        "bad_obstacle_type",
        GOOD + "obstacles:\n  - {type: blob, center: [0, 0]}\n",
        ["6:5", "obstacles.0", "box, cylinder, wall"],
    ),
    (
        "box_negative_size",
        GOOD + "obstacles:\n  - {type: box, center: [0, 0], size: [1, -1]}\n",
        ["6:43", "obstacles.0.size.1", "greater than 0"],
    ),
    ("two_people_sources", GOOD + "people: {file: a.txt, dataset: b.txt}\n", ["5:9", "people", "exactly one"]),
    (
        "lidar_rate_vs_control",
        GOOD + "lidar: {rate_hz: 7}\n",
        ["5:18", "lidar.rate_hz", "whole number of control periods"],
    ),
    ("syntax", GOOD + "robot: {start: [1, 2\n", ["YAML syntax"]),
    ("empty", "", ["1:1", "empty"]),
    ("not_a_mapping", "- 1\n- 2\n", ["1:1", "must be a mapping"]),
    (
        "wall_one_point",
        GOOD + "obstacles:\n  - {type: wall, points: [[0, 0]]}\n",
        ["6:26", "obstacles.0.points", "at least 2"],
    ),
    ("range_order", GOOD + "lidar: {range_min_m: 5, range_max_m: 4}\n", ["5:8", "lidar", "below range_max_m"]),
    ("merge_key", "base: &b {x: 1}\n" + GOOD + "other:\n  <<: *b\n", ["7:3", "merge keys"]),
    # 2.05 s is 20.5 control periods of 0.1 s: no control step ends there
    (
        "timeout_not_whole_steps",
        GOOD.replace("timeout_s: 10", "timeout_s: 2.05"),
        ["3:12", "timeout_s", "not a whole number of control periods", "use 2 or 2.1"],
    ),
    (
        "timeout_vs_period",
        GOOD + "physics: {control_period_s: 0.3}\nlidar: {rate_hz: 3.3333333333333335}\n",
        ["3:12", "timeout_s", "use 9.9 or 10.2"],
    ),
    ("name_dotdot", GOOD.replace("name: ok", 'name: ".."'), ["2:7", "name", "single folder name"]),
    ("name_dot", GOOD.replace("name: ok", "name: ."), ["2:7", "name", "single folder name"]),
    ("name_hidden", GOOD.replace("name: ok", "name: .hidden"), ["2:7", "name", "not starting with '.'"]),
    ("name_slash", GOOD.replace("name: ok", "name: a/b"), ["2:7", "name", "single folder name"]),
    ("name_too_long", GOOD.replace("name: ok", "name: " + "a" * 101), ["2:7", "name", "at most 100"]),
    ("version_string", GOOD.replace("version: 1", 'version: "1"'), ["1:10", "version", "must be 1", "integer"]),
    # the goal (1, 2) is 2.24 m from the start (0, 0)
    (
        "goal_at_start",
        GOOD.replace("goal: {x: 1.0, y: 2.0}", "goal: {x: 0.1, y: 0.1}"),
        ["4:7", "goal", "within tolerance_m", "t = 0"],
    ),
    # the goal (1, 2) is 0.8 m inside the box's left edge (x = 0.2), more than the tolerance 0.3 m
    (
        "goal_in_box",
        GOOD + "obstacles:\n  - {type: box, center: [1.2, 2.0], size: [2.0, 2.0], yaw_rad: 0}\n",
        ["4:7", "goal", "0.8 m inside its edge (obstacles.0, a box)"],
    ),
    (
        "goal_in_cylinder",
        GOOD + "obstacles:\n  - {type: wall, points: [[5, 5], [6, 6]]}\n"
        "  - {type: cylinder, center: [1.0, 2.5], radius_m: 1.0}\n",
        ["4:7", "goal", "0.5 m inside its edge (obstacles.1, a cylinder)"],
    ),
    # a 2 m thick wall reaches 1 m past its end point (1, 1.5), to y = 2.5: the goal is 0.5 m inside
    (
        "goal_in_wall_end",
        GOOD + "obstacles:\n  - {type: wall, points: [[1, -3], [1, 1.5]], thickness_m: 2}\n",
        ["4:7", "goal", "0.5 m inside its edge (obstacles.0, a wall)"],
    ),
    # 0.25 m inside the box's edge (x = 0.75): within the tolerance 0.3 m, but the base centre stays
    # 0.178 m (the chassis radius) outside the edge, 0.428 m from the goal
    (
        "goal_out_of_reach",
        GOOD + "obstacles:\n  - {type: box, center: [2.0, 2.0], size: [2.5, 2.0], yaw_rad: 0}\n",
        ["4:7", "goal", "0.25 m inside its edge", "chassis radius", "cannot come within tolerance_m"],
    ),
    (
        "dataset_escapes",
        GOOD + "people: {dataset: ../../../../etc/passwd}\n",
        ["5:19", "people.dataset", "'..' is not allowed"],
    ),
    ("dataset_absolute", GOOD + "people: {dataset: /etc/passwd}\n", ["5:19", "people.dataset", "relative to the data"]),
    ("dataset_empty_list", GOOD + "people: {dataset: []}\n", ["5:19", "people.dataset", "an empty list"]),
    (
        "dataset_one_of_a_list_escapes",
        GOOD + "people: {dataset: [zara1/test/crowds_zara01.txt, ../x.txt]}\n",
        ["5:19", "people.dataset", "'../x.txt': '..' is not allowed"],
    ),
    # biwi_eth's steps last 2/3 s, ZARA's 0.4 s: one clock cannot replay both
    (
        "datasets_of_two_time_bases",
        GOOD + "people: {dataset: [zara1/test/crowds_zara01.txt, eth/test/biwi_eth.txt]}\n",
        ["people.seconds_per_step", "different time bases (0.4 s, 0.666667 s per step)"],
    ),
]


@pytest.mark.parametrize("name,text,expected", BAD, ids=[b[0] for b in BAD])
def test_malformed_scenario_names_file_line_and_field(
    tmp_path: Path, name: str, text: str, expected: list[str]
) -> None:
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    with pytest.raises(scenario.ScenarioError) as err:
        scenario.load(path)
    message = str(err.value)
    assert str(path) in message
    for part in expected:
        assert part in message, f"{part!r} not in {message!r}"


def test_yaml_numbers_follow_yaml_1_2(tmp_path: Path) -> None:
    # PyYAML alone reads 1e-3 as the string "1e-3"; ours reads a float
    path = tmp_path / "s.yaml"
    path.write_text(GOOD + "physics: {timestep_s: 1e-3, control_period_s: 1.0E-1}\n")
    sc, _ = scenario.load(path)
    assert sc.physics.timestep_s == 0.001
    assert sc.physics.substeps == 100


def test_defaults_are_the_paper_and_vendor_values(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(GOOD)
    sc, _ = scenario.load(path)
    lim = sc.robot.limits
    assert (lim.v_max_mps, lim.w_max_radps, lim.a_max_mps2, lim.alpha_max_radps2) == (0.7, 1.0, 0.5, 3.2)
    assert (sc.lidar.beams, sc.lidar.rate_hz, sc.lidar.range_min_m, sc.lidar.range_max_m, sc.lidar.noise_sigma_m) == (
        800,
        10.0,
        0.15,
        12.0,
        0.01,
    )
    assert (sc.physics.timestep_s, sc.physics.control_period_s, sc.physics.substeps) == (0.002, 0.1, 50)
    assert sc.lidar_every == 1


def test_every_shipped_scenario_validates() -> None:
    files = sorted((REPO / "scenarios").glob("*.yaml"))
    assert len(files) >= 3
    for f in files:
        sc, _ = scenario.load(f)
        assert sc.name == f.stem


def test_hash_is_stable_and_sensitive(tmp_path: Path) -> None:
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text(GOOD)
    b.write_text(GOOD.replace("y: 2.0", "y: 2.5"))
    sa, sb = scenario.load(a)[0], scenario.load(b)[0]
    assert sa.sha256() == scenario.load(a)[0].sha256()
    assert sa.sha256() != sb.sha256()


def test_people_path_resolution(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(GOOD + "people: {dataset: univ/test/students003.txt}\n")
    sc, p = scenario.load(path)
    with pytest.raises(scenario.DataDirError, match="--data-dir DIR or set TWIN_DATA"):
        scenario.people_paths(sc, p, None)
    with pytest.raises(scenario.DataDirError, match="does not exist"):
        scenario.people_paths(sc, p, tmp_path / "nope")
    with pytest.raises(scenario.DataDirError, match="is not a directory"):
        scenario.people_paths(sc, p, path)
    with pytest.raises(scenario.DataDirError, match="not found under"):
        scenario.people_paths(sc, p, tmp_path)
    (tmp_path / "univ" / "test" / "students003.txt").mkdir(parents=True)
    with pytest.raises(scenario.DataDirError, match="is a directory, not a people file, under"):
        scenario.people_paths(sc, p, tmp_path)
    # a superposed list: every file is looked for, and named when missing
    (tmp_path / "univ" / "test" / "students003.txt").rmdir()
    for f in ("zara1/a.txt", "zara2/b.txt"):
        (tmp_path / f).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / f).write_text("0 1 0 0\n")
    path.write_text(GOOD + "people: {dataset: [zara1/a.txt, zara2/b.txt]}\n")
    sc, p = scenario.load(path)
    assert scenario.people_paths(sc, p, tmp_path) == (tmp_path / "zara1/a.txt", tmp_path / "zara2/b.txt")
    (tmp_path / "zara2/b.txt").unlink()
    with pytest.raises(scenario.DataDirError, match="people.dataset 'zara2/b.txt' not found under"):
        scenario.people_paths(sc, p, tmp_path)
    (tmp_path / "crowd").mkdir()
    path.write_text(GOOD + "people: {file: crowd}\n")
    sc, p = scenario.load(path)
    with pytest.raises(scenario.DataDirError, match="people.file 'crowd' is a directory"):
        scenario.people_paths(sc, p, None)


def test_validation_imports_no_mujoco() -> None:
    code = textwrap.dedent(f"""
        import sys
        from twin import scenario
        scenario.load({str(REPO / "scenarios" / "default.yaml")!r})
        scenario.json_schema()
        bad = [m for m in ("mujoco", "dm_control", "torch") if m in sys.modules]
        assert not bad, bad
    """)
    subprocess.run([sys.executable, "-c", code], check=True)


def test_schema_command_prints_json_schema() -> None:
    out = subprocess.run([sys.executable, "-m", "twin.cli", "schema"], check=True, capture_output=True, text=True)
    schema = json.loads(out.stdout)
    assert schema["title"] == "Scenario"
    assert {"version", "name", "goal", "timeout_s"} <= set(schema["required"])


def test_goal_reachable_within_its_tolerance_is_fine(tmp_path: Path) -> None:
    # the wall's end cap reaches from its end point (1.06, 2) to x = 1.01: the goal (1, 2) is 0.01 m clear;
    # the box covers the goal, but only 0.1 m deep (its top edge at y = 2.1): the base centre, kept the
    # chassis radius 0.178 m outside that edge, can come within 0.278 m of the goal, inside the 0.3 m tolerance
    path = tmp_path / "s.yaml"
    path.write_text(
        GOOD + "obstacles:\n  - {type: wall, points: [[1.06, 2.0], [5.0, 2.0]]}\n"
        "  - {type: box, center: [1.0, 1.0], size: [3.0, 2.2]}\n"
    )
    assert scenario.load(path)[0].goal.x == 1.0


def test_overrides_meet_the_schema_and_name_the_flag(tmp_path: Path) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(GOOD)
    sc, _ = scenario.load(path, {"--seed": (("seed",), 2**63 - 1), "--planner": (("planner",), {"name": "mppi"})})
    assert sc.seed == 2**63 - 1 and sc.planner.name == "mppi" and sc.planner.params == {}
    with pytest.raises(scenario.ScenarioError, match=r"^--seed: seed: Input should be less than 9223372036854775808"):
        scenario.load(path, {"--seed": (("seed",), 2**63)})


def test_unreadable_files_name_line_and_column(tmp_path: Path) -> None:
    latin1 = tmp_path / "latin1.yaml"
    latin1.write_bytes(b"version: 1\nname: caf\xe9\n")  # 0xe9 is the 10th character of line 2
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"version: 1\n\xc3\xa9b\x00cd\n")  # valid UTF-8: the NUL is the 3rd character of line 2
    control = tmp_path / "control.yaml"
    control.write_bytes(b"version: 1\nname: a\x01b\n")
    expected = {
        latin1: f"{latin1}:2:10: not UTF-8 text (byte 0xe9)",
        binary: f"{binary}:2:3: character 0x00 is not allowed in YAML text (a binary file?)",
        control: f"{control}:2:8: character 0x01 is not allowed",
        tmp_path: f"{tmp_path}: is a directory",
    }
    for path, message in expected.items():
        with pytest.raises(scenario.ScenarioError) as err:
            scenario.load(path)
        assert str(err.value).startswith(message), str(err.value)


def test_output_dir_is_relative_to_the_scenario_file(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "s.yaml"
    path.parent.mkdir()
    path.write_text(GOOD + "outputs: {dir: out}\n")
    sc, p = scenario.load(path)
    assert scenario.output_dir(sc, p, REPO) == tmp_path / "sub" / "out"
    path.write_text(GOOD)
    sc, p = scenario.load(path)
    assert scenario.output_dir(sc, p, REPO) == REPO / "renders" / "ok"


def test_memory_advice_stops_at_the_schema_maximum() -> None:
    maximum = scenario.json_schema()["$defs"]["Physics"]["properties"]["memory_mb"]["maximum"]
    assert maximum == scenario.MEMORY_MB_MAX
    assert scenario.memory_fix(64).startswith(f"raise physics.memory_mb (now 64, at most {maximum})")
    at_max = scenario.memory_fix(maximum)
    assert "raise" not in at_max and f"at its maximum ({maximum}): replay fewer people" in at_max


def test_static_map_size_is_bounded_naming_the_far_field(tmp_path: Path) -> None:
    from twin import staticmap

    path = tmp_path / "s.yaml"
    # x from -3 to 3003.7 m at 0.05 m is about 60 000 columns: far over the 4 million cells
    path.write_text(
        GOOD + "obstacles:\n  - {type: cylinder, center: [1.5, -0.9], radius_m: 0.25}\n"
        "  - {type: box, center: [3000, 2], size: [1, 1]}\n"
    )
    sc, p = scenario.load(path)
    with pytest.raises(scenario.FieldError) as err:
        staticmap.from_scenario(sc)
    assert err.value.field == ("obstacles", "1") and "at most 4000000" in err.value.message
    assert scenario.locate(p, err.value.field) == f"{p}:7:5"


@pytest.mark.parametrize("left_edge_x", [1.1, 1.2, 0.9])
def test_a_goal_the_base_centre_can_reach_is_accepted(tmp_path: Path, left_edge_x: float) -> None:
    # the goal (1, 2) 0.1 m outside, 0.2 m outside and 0.1 m inside a box's left edge: the base centre
    # can stop 0.178 m (the chassis radius) outside the edge, at most 0.278 m from the goal, within 0.3 m
    box = f"obstacles:\n  - {{type: box, center: [{left_edge_x + 1.0}, 2.0], size: [2.0, 2.0], yaw_rad: 0}}\n"
    path = tmp_path / "near.yaml"
    path.write_text(GOOD + box)
    scenario.load(path)


def test_the_chassis_radius_is_the_robot_files(tmp_path: Path) -> None:
    import mujoco

    from twin import names

    model = mujoco.MjModel.from_xml_path(str(names.ROBOT_XML))
    chassis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, names.CHASSIS_GEOM)
    assert model.geom_type[chassis] == mujoco.mjtGeom.mjGEOM_CYLINDER
    assert scenario.chassis_radius_m() == model.geom_size[chassis][0] == 0.178


@pytest.mark.parametrize("dataset", ["../../../../etc/passwd", "/etc/passwd", "5"])
def test_a_bad_dataset_is_one_error_at_its_field(tmp_path: Path, dataset: str) -> None:
    # the default seconds_per_step is worked out from the file name; a bad name must not add a
    # second error at that default
    path = tmp_path / "s.yaml"
    path.write_text(GOOD + f"people: {{dataset: {dataset}}}\n")
    with pytest.raises(scenario.ScenarioError) as err:
        scenario.load(path)
    assert len(err.value.problems) == 1 and ": people.dataset: " in err.value.problems[0], err.value.problems


def test_capsule_people_hash_as_before_the_body_field_and_logs_keep_it(tmp_path: Path) -> None:
    # every person was a capsule before `people.body` came: a capsule scenario keeps its identity (the
    # regression goldens hold those hashes), a legged one is another scenario, and the log's JSON,
    # which a re-render rebuilds the world from, keeps the field either way
    base = {"version": 1, "name": "b", "timeout_s": 1.0, "goal": {"x": 1.0, "y": 0.0}}
    capsule = scenario.Scenario.model_validate({**base, "people": {"file": "p.txt", "body": "capsule"}})
    legged = scenario.Scenario.model_validate({**base, "people": {"file": "p.txt"}})
    assert legged.people.body == "legged"  # the default
    doc = json.loads(capsule.canonical_json())
    assert doc["people"]["body"] == "capsule"
    del doc["people"]["body"], doc["robot"]["start"]["v_mps"], doc["robot"]["start"]["w_radps"], doc["scene"]
    del doc["visuals"]
    assert (
        capsule.sha256() == hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    )
    assert legged.sha256() != capsule.sha256()
    again = scenario.Scenario.model_validate_json(capsule.canonical_json())  # as twin.logread reads a log
    assert again.people.body == "capsule" and again.sha256() == capsule.sha256()


def test_drawn_boxes_and_no_visuals_hash_as_before_those_fields() -> None:
    # boxes were all drawn and no scenario had visual meshes before `drawn` and `visuals` came
    base = {"version": 1, "name": "b", "timeout_s": 1.0, "goal": {"x": 1.0, "y": 0.0}}
    box = {"type": "box", "center": (3.0, 0.0), "size": (1.0, 1.0)}
    drawn = scenario.Scenario.model_validate({**base, "obstacles": (box,)})
    doc = json.loads(drawn.canonical_json())
    assert doc["obstacles"][0]["drawn"] is True and doc["visuals"] == []
    del doc["obstacles"][0]["drawn"], doc["visuals"], doc["robot"]["start"]["v_mps"]
    del doc["robot"]["start"]["w_radps"], doc["scene"]
    assert drawn.sha256() == hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    hidden = scenario.Scenario.model_validate({**base, "obstacles": ({**box, "drawn": False},)})
    decorated = scenario.Scenario.model_validate({**base, "obstacles": (box,), "visuals": ({"file": "/m.obj"},)})
    assert len({drawn.sha256(), hidden.sha256(), decorated.sha256()}) == 3
