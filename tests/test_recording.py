"""The MCAP log: real files written by the twin and read back with the mcap / mcap_ros2 libraries.

The recorded scenario runs 2 simulated seconds at a 0.05 s control period with the lidar at
10 Hz, so /scan must come at every second control step: 41 control steps (t = 0, 0.05, ..., 2.0)
and 21 scans. Three people: 1 walks the whole time, 2 leaves after 0.8 s (a DELETE marker), 3
arrives at 0.8 s. A cylinder 0.25 m behind the lidar, nearer than range_min_m = 0.5 m, gives
-inf returns; range_max_m = 4 m gives +inf ones.
"""

from __future__ import annotations

import dataclasses
import io
import json
import math
import os
import signal
import struct
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from tests.helpers import REPO, write_people, write_scenario
from twin import logread, outputs, recording, ros_msgs, scenario, staticmap
from twin.episode import Episode, StepView

DT_S, T_S, LIDAR_HZ = 0.05, 2.0, 10.0
N_STEPS = round(T_S / DT_S) + 1  # 41: t = 0 ... 2.0 inclusive
N_SCANS = round(T_S * LIDAR_HZ) + 1  # 21

SCENARIO = f"""\
version: 1
name: rec
seed: 3
timeout_s: {T_S}
physics: {{control_period_s: {DT_S}}}
goal: {{x: 8.0, y: 0.0}}
lidar: {{beams: 360, rate_hz: {LIDAR_HZ}, range_min_m: 0.5, range_max_m: 4.0}}
people: {{file: people.txt}}
obstacles:
  - {{type: cylinder, center: [-0.45, 0.0], radius_m: 0.1}}
"""


def _people_rows() -> list[tuple[int, int, float, float]]:
    rows = []
    for f in range(0, 70, 10):  # 0.4 s per frame step: 0 ... 2.4 s
        rows.append((f, 1, 3.0, -2.0 + 0.02 * f))
        if f <= 20:
            rows.append((f, 2, 5.0, 1.0 + 0.01 * f))
        else:
            rows.append((f, 3, 4.0, -1.5 - 0.01 * f))
    return rows


@dataclass
class Seen:
    """A copy of what an observer saw at one step (the view's arrays are not kept)."""

    step: int
    t_s: float
    pose: np.ndarray
    velocity: np.ndarray
    scan: np.ndarray
    command: tuple[float, float]
    people_ids: np.ndarray
    people_xy: np.ndarray
    people_visible: np.ndarray
    plan: np.ndarray | None


@dataclass
class Run:
    log: Path
    episode: Episode
    result: object
    seen: list[Seen]


def _record(folder: Path, scenario_path: Path, recorder: bool = True) -> Run:
    sc, path = scenario.load(scenario_path)
    ep = Episode.build(sc, path, None)
    seen: list[Seen] = []

    def capture(view: StepView) -> None:
        o, plan = view.observation, view.info.plan_world
        seen.append(
            Seen(
                view.step,
                view.t_s,
                o.pose_world.copy(),
                o.velocity.copy(),
                o.scan_ranges_m.copy(),
                (view.command.v_mps, view.command.w_radps),
                view.people_ids.copy(),
                view.people_xy.copy(),
                view.people_visible.copy(),
                None if plan is None else plan.copy(),
            )
        )

    log = folder / "run.mcap"
    observers = (capture,)
    rec = None
    if recorder:
        rec = recording.Recorder(log, ep)
        observers = (capture, rec)
    result = ep.run(step_observers=observers)
    if rec is not None:
        rec.finish(result)
    return Run(log, ep, result, seen)


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("scenario")
    write_people(d, _people_rows())
    return write_scenario(d, SCENARIO)


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory, scenario_file: Path) -> Run:
    return _record(tmp_path_factory.mktemp("run"), scenario_file)


def _decoded(path: Path) -> list[tuple[str, int, int, bytes, object]]:
    """(topic, log_time, publish_time, payload, decoded) of every message, in file order."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [
            (c.topic, m.log_time, m.publish_time, bytes(m.data), d)
            for _, c, m, d in reader.iter_decoded_messages(log_time_order=False)
        ]


def _stamp_ns(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _headers(msg) -> list:
    """Every std_msgs/Header in a decoded message (top level, transforms, markers, poses)."""
    out = [msg.header] if hasattr(msg, "header") else []
    for items in ("transforms", "markers", "poses"):
        out.extend(m.header for m in getattr(msg, items, []))
    return out


# ---------------------------------------------------------------------------------------------
# Content
# ---------------------------------------------------------------------------------------------


def test_every_message_decodes_and_counts_match_the_rates(run: Run) -> None:
    messages = _decoded(run.log)
    counts: dict[str, int] = {}
    for topic, *_ in messages:
        counts[topic] = counts.get(topic, 0) + 1
    assert run.result.metrics["termination"] == "timeout" and run.result.metrics["steps"] == N_STEPS
    for topic in ("/tf", "/odom", "/cmd_vel", "/metrics", "/people", "/plan", "/plan/samples"):
        assert counts[topic] == N_STEPS, topic  # control rate
    assert counts["/scan"] == N_SCANS  # lidar rate: every second control step
    assert counts["/goal"] == 1 and counts["/map"] == 1 and counts["/metrics/summary"] == 1
    assert "/predictions" not in counts  # DWA predicts nobody
    with open(run.log, "rb") as f:
        summary = make_reader(f).get_summary()
    assert summary.statistics.message_count == len(messages)


def test_every_payload_is_what_mcap_ros2_encodes(run: Run) -> None:
    # twin.cdr writes the payloads; mcap_ros2's own encoder, fed each decoded message, gives the same bytes
    from mcap_ros2._dynamic import serialize_dynamic

    with open(run.log, "rb") as f:
        schemas = {s.name: s.data.decode() for s in make_reader(f).get_summary().schemas.values()}
    encoders = {name: serialize_dynamic(name, text)[name] for name, text in schemas.items()}
    with open(run.log, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        checked = set()
        for schema, _, m, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert encoders[schema.name](decoded) == bytes(m.data), schema.name
            checked.add(schema.name)
    assert len(checked) == len(schemas) == 9  # tf, odom, scan, markers, cmd_vel, goal, map, path, diagnostics


def test_the_map_is_the_static_map_on_a_latched_channel(run: Run) -> None:
    grid = staticmap.from_scenario(run.episode.scenario)  # what every observation carries (built the same way)
    maps = [msg for topic, _, _, _, msg in _decoded(run.log) if topic == "/map"]
    assert len(maps) == 1 and grid is not None
    m = maps[0]
    rows, cols = grid.occupied.shape
    assert (m.info.width, m.info.height) == (cols, rows) and m.header.frame_id == "world"
    assert m.info.resolution == pytest.approx(grid.resolution_m)
    assert (m.info.origin.position.x, m.info.origin.position.y) == tuple(grid.origin_xy)
    data = np.array(m.data, dtype=np.int8).reshape(rows, cols)
    np.testing.assert_array_equal(data == 100, grid.occupied)
    assert set(np.unique(data)) == {0, 100}
    # the cylinder of radius 0.1 at (-0.45, 0): the cell under its centre is occupied, one 0.3 m away free
    cell = np.floor((np.array([[-0.45, 0.0], [-0.15, 0.0]]) - grid.origin_xy) / grid.resolution_m).astype(int)
    assert data[cell[0, 1], cell[0, 0]] == 100 and data[cell[1, 1], cell[1, 0]] == 0
    with open(run.log, "rb") as f:
        channels = {c.topic: c for c in make_reader(f).get_summary().channels.values()}
    qos = yaml.safe_load(channels["/map"].metadata["offered_qos_profiles"])
    assert qos[0]["durability"] == 1 and qos[0]["reliability"] == 1 and qos[0]["depth"] == 1  # transient local
    assert "offered_qos_profiles" not in channels["/scan"].metadata


def test_times_are_simulation_time_and_strictly_increase(run: Run) -> None:
    steps_ns = {round(s.t_s * 1e9) for s in run.seen}
    last: dict[str, int] = {}
    for topic, log_time, publish_time, _, msg in _decoded(run.log):
        assert publish_time == log_time, topic
        assert log_time in steps_ns, (topic, log_time)  # a control-step instant, never the wall clock
        assert log_time > last.get(topic, -1), f"{topic}: {log_time} after {last.get(topic)}"
        last[topic] = log_time
        for h in _headers(msg):
            assert _stamp_ns(h) == log_time, topic
    scans = [lt for topic, lt, *_ in _decoded(run.log) if topic == "/scan"]
    assert scans == [round(s.t_s * 1e9) for s in run.seen if s.step % 2 == 0]
    assert max(last.values()) == round(T_S * 1e9)


def test_scan_fields_are_the_lidars(run: Run) -> None:
    lidar = run.episode.lidar
    scans = [msg for topic, *_, msg in _decoded(run.log) if topic == "/scan"]
    expected = [s.scan for s in run.seen if s.step % 2 == 0]
    assert len(scans) == len(expected) == N_SCANS
    for msg, ranges in zip(scans, expected):
        got = np.array(msg.ranges, dtype=np.float32)
        assert np.array_equal(got, ranges.astype(np.float32))  # inf == inf, -inf == -inf
        assert msg.header.frame_id == "laser"
        assert msg.angle_min == np.float32(lidar.angle_min_rad)
        assert msg.angle_increment == np.float32(lidar.angle_increment_rad)
        assert msg.angle_max == np.float32(lidar.angle_min_rad + 359 * lidar.angle_increment_rad)
        assert (msg.range_min, msg.range_max) == (0.5, 4.0)
        assert msg.scan_time == np.float32(0.1) and msg.intensities == []
    first = np.array(scans[0].ranges)
    assert np.isposinf(first).any() and np.isneginf(first).any() and np.isfinite(first).any()


def test_schemas_hold_full_ros2_definitions(run: Run) -> None:
    with open(run.log, "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        summary = reader.get_summary()
    assert header.profile == "ros2"
    schemas = {s.name: s for s in summary.schemas.values()}
    assert set(schemas) == {ros_msgs.schema_name(t) for t in recording.TOPIC_TYPES.values()}
    for s in schemas.values():
        assert s.encoding == "ros2msg"
        assert s.name.count("/msg/") == 1
    scan = schemas["sensor_msgs/msg/LaserScan"].data.decode()
    assert "MSG: std_msgs/Header" in scan and "MSG: builtin_interfaces/Time" in scan
    assert "\n" + "=" * 80 + "\nMSG: std_msgs/Header\n" in scan
    markers = schemas["visualization_msgs/msg/MarkerArray"].data.decode()
    for dep in (
        "visualization_msgs/Marker",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "std_msgs/ColorRGBA",
        "sensor_msgs/CompressedImage",
        "visualization_msgs/UVCoordinate",
        "visualization_msgs/MeshFile",
        "builtin_interfaces/Duration",
    ):
        assert markers.count(f"MSG: {dep}\n") == 1, dep
    assert {c.message_encoding for c in summary.channels.values()} == {"cdr"}
    assert {c.topic for c in summary.channels.values()} == set(recording.TOPIC_TYPES) - {"/predictions"}


def test_full_text_matches_rosbag2_layout() -> None:
    # hand-written: LaserScan's own text, then Header (its only dependency), then Header's Time
    sep = "=" * 80
    assert ros_msgs.full_text("sensor_msgs/msg/LaserScan") == (
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities\n"
        f"\n{sep}\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
        f"\n{sep}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
    )
    # a bare type inside a package is qualified with that package on its MSG: line
    assert "MSG: geometry_msgs/Point\n" in ros_msgs.full_text("geometry_msgs/Pose")
    with pytest.raises(KeyError, match="no message definition"):
        ros_msgs.full_text("std_msgs/msg/Nothing")


def test_metadata_has_what_a_rerun_and_a_rerender_need(run: Run) -> None:
    with open(run.log, "rb") as f:
        meta = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    twin_meta = meta["twin"]
    sc = run.episode.scenario
    assert twin_meta["scenario_json"] == sc.canonical_json()
    assert twin_meta["scenario_sha256"] == sc.sha256()
    assert twin_meta["seed"] == "3" and twin_meta["planner_name"] == "dwa"
    assert json.loads(twin_meta["planner_params_json"]) == {}
    assert isinstance(json.loads(twin_meta["planner_resolved_params_json"]), dict)  # DWAParams, resolved
    assert twin_meta["git_revision"]  # a hash, hash-dirty, or "unknown"
    for lib in ("mujoco", "dm_control", "numpy", "torch"):
        assert twin_meta[f"version.{lib}"] not in ("", "unknown"), lib
    assert json.loads(twin_meta["people_ids_json"]) == run.episode.people_ids.tolist() == [1, 2, 3]
    assert twin_meta["people_count"] == "3"
    result = meta["twin.result"]
    assert result["status"] == "complete"
    assert json.loads(result["metrics_json"]) == run.result.metrics


def test_tf_odom_people_and_commands_are_the_episodes(run: Run) -> None:
    by_topic: dict[str, list] = {}
    for topic, _, _, _, msg in _decoded(run.log):
        by_topic.setdefault(topic, []).append(msg)
    lidar = run.episode.lidar
    for s, tf, odom, cmd, people in zip(
        run.seen, by_topic["/tf"], by_topic["/odom"], by_topic["/cmd_vel"], by_topic["/people"]
    ):
        base, laser = tf.transforms
        assert (base.header.frame_id, base.child_frame_id) == ("world", "base_link")
        assert (laser.header.frame_id, laser.child_frame_id) == ("base_link", "laser")
        p, q = base.transform.translation, base.transform.rotation
        assert math.isclose(p.x, s.pose[0], abs_tol=1e-12) and math.isclose(p.y, s.pose[1], abs_tol=1e-12)
        assert abs(p.z) < 0.05  # the base origin rests near the floor; z comes from the physics
        yaw = math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))
        assert math.isclose(math.remainder(yaw - s.pose[2], 2 * math.pi), 0.0, abs_tol=1e-9)
        lt = laser.transform  # the lidar's own pose in the base frame, exactly
        assert [lt.translation.x, lt.translation.y, lt.translation.z] == lidar.position_in_base_m.tolist()
        assert [lt.rotation.w, lt.rotation.x, lt.rotation.y, lt.rotation.z] == lidar.quat_in_base_wxyz.tolist()
        # and that pose is the model's site: pos="-0.098 0 0.637" quat="0 0 0 1" (facing backwards)
        assert np.allclose([lt.translation.x, lt.translation.y, lt.translation.z], [-0.098, 0.0, 0.637], atol=1e-9)
        laser_yaw = 2 * math.atan2(lt.rotation.z, lt.rotation.w)
        assert math.isclose(math.remainder(laser_yaw - lidar.yaw_in_base_rad, 2 * math.pi), 0.0, abs_tol=1e-9)
        assert math.isclose(abs(lidar.yaw_in_base_rad), math.pi, abs_tol=1e-9)
        assert lidar.origin_base.tolist() == lidar.position_in_base_m[:2].tolist()
        assert (odom.twist.twist.linear.x, odom.twist.twist.angular.z) == tuple(s.velocity)
        assert (cmd.linear.x, cmd.angular.z) == s.command
        added = {m.id: m for m in people.markers if m.action == ros_msgs.MARKER_ADD}
        assert sorted(added) == sorted(s.people_ids[s.people_visible].tolist())
        for i in np.flatnonzero(s.people_visible):
            m = added[int(s.people_ids[i])]
            assert m.ns == "people" and m.type == ros_msgs.MARKER_CYLINDER
            assert (m.pose.position.x, m.pose.position.y) == tuple(s.people_xy[i])
    deletes = [
        (k, m.id)
        for k, msg in enumerate(by_topic["/people"])
        for m in msg.markers
        if m.action == ros_msgs.MARKER_DELETE
    ]
    # person 2's track ends at 0.8 s (step 16): deleted once, at the first step it is off stage
    assert len(deletes) == 1 and deletes[0][1] == 2
    k = deletes[0][0]
    assert 2 in run.seen[k - 1].people_ids[run.seen[k - 1].people_visible]
    assert 2 not in run.seen[k].people_ids[run.seen[k].people_visible]
    samples = by_topic["/plan/samples"][0].markers
    assert samples[0].action == ros_msgs.MARKER_DELETEALL and 1 <= len(samples) - 1 <= 16
    assert {m.type for m in samples[1:]} == {ros_msgs.MARKER_LINE_STRIP}


def test_read_log_gives_the_step_records(run: Run) -> None:
    log = logread.read_log(run.log)
    assert log.complete and len(log.steps) == N_STEPS
    assert log.summary == run.result.metrics
    assert log.scenario() == run.episode.scenario
    # a log from before `people.body` (no such key in its JSON) replayed capsules, and reads so
    old = json.loads(log.scenario_json)
    assert old["people"]["body"] == run.episode.scenario.people.body
    del old["people"]["body"]
    assert dataclasses.replace(log, scenario_json=json.dumps(old)).scenario().people.body == "capsule"
    assert log.people_ids.tolist() == [1, 2, 3]
    assert log.scan_angles_rad.shape == (360,)
    assert np.allclose(log.scan_angles_rad, run.episode.lidar.angles_rad)
    assert log.message_counts["/scan"] == N_SCANS
    for rec, s in zip(log.steps, run.seen):
        assert rec.t_ns == round(s.t_s * 1e9)
        assert np.allclose(rec.position_m[:2], s.pose[:2], atol=1e-12)
        assert math.isclose(math.remainder(rec.yaw_rad - s.pose[2], 2 * math.pi), 0.0, abs_tol=1e-9)
        assert tuple(rec.command) == s.command
        visible = s.people_visible
        order = np.argsort(s.people_ids[visible])
        assert rec.people_ids.tolist() == s.people_ids[visible][order].tolist()
        assert np.array_equal(rec.people_xy, s.people_xy[visible][order])
        assert rec.scan_is_new == (s.step % 2 == 0)
        newest = run.seen[s.step - s.step % 2].scan
        assert np.array_equal(rec.scan_ranges_m, newest.astype(np.float32))
        assert np.allclose(rec.plan[:, :2], s.plan[:, :2]) and rec.samples_xy.shape[2] == 2
        assert rec.metrics["t_s"] == s.t_s and "total" in rec.cost_terms
        assert rec.predictions_xy is None and rec.prediction_ids is None


# ---------------------------------------------------------------------------------------------
# Determinism and non-interference
# ---------------------------------------------------------------------------------------------


def test_same_seed_gives_identical_message_streams(run: Run, scenario_file: Path, tmp_path: Path) -> None:
    again = _record(tmp_path, scenario_file)
    first = [(t, lt, pt, data) for t, lt, pt, data, _ in _decoded(run.log)]
    second = [(t, lt, pt, data) for t, lt, pt, data, _ in _decoded(again.log)]
    assert first == second


def test_recording_does_not_change_the_simulation(run: Run, scenario_file: Path, tmp_path: Path) -> None:
    bare = _record(tmp_path, scenario_file, recorder=False)
    assert not (tmp_path / "run.mcap").exists()
    assert np.array_equal(bare.result.final_state, run.result.final_state)
    assert bare.result.metrics == run.result.metrics


# ---------------------------------------------------------------------------------------------
# Files: crash safety, interrupts, stale temps
# ---------------------------------------------------------------------------------------------

LONG = """\
version: 1
name: long
timeout_s: 300
physics: {control_period_s: 0.05}
goal: {x: 100.0, y: 0.0}
people: {file: people.txt}
"""


def _child(tmp_path: Path, out: Path) -> subprocess.Popen:
    write_people(tmp_path, _people_rows())
    path = write_scenario(tmp_path, LONG, name="long")
    env = {k: v for k, v in os.environ.items() if k != "TWIN_DATA"}
    return subprocess.Popen(
        [sys.executable, "-m", "twin.cli", "run", str(path), "--out", str(out), "--no-progress"],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def _records(data: bytes) -> tuple[int, int]:
    """(end of the last whole record, whole chunk records) of an MCAP byte string, by its framing."""
    pos, chunks = 8, 0
    while pos + 9 <= len(data):
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if pos + 9 + length > len(data):
            break
        pos += 9 + length
        chunks += opcode == Opcode.CHUNK
    return pos, chunks


def _wait_for_chunks(child: subprocess.Popen, temp: Path, n: int, timeout_s: float = 120.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        assert child.poll() is None, child.stderr.read().decode()
        if temp.is_file() and _records(temp.read_bytes())[1] >= n:
            return
        time.sleep(0.05)
    child.kill()
    pytest.fail(f"no {n} complete chunks in {temp} after {timeout_s} s")


def test_sigkill_leaves_readable_chunks_and_the_next_run_cleans_up(tmp_path: Path, scenario_file: Path) -> None:
    out = tmp_path / "out"
    child = _child(tmp_path, out)
    temp = outputs.temp_path(out / "run.mcap", child.pid)
    _wait_for_chunks(child, temp, 3)
    child.send_signal(signal.SIGKILL)
    child.communicate(timeout=60)
    assert child.returncode == -signal.SIGKILL
    assert not (out / "run.mcap").exists()  # never under the final name unless complete
    data = temp.read_bytes()
    end, n_chunks = _records(data)
    assert n_chunks >= 3
    # the messages inside the whole chunks, counted chunk by chunk
    in_chunks = 0
    for record in _chunk_records(data[:end]):
        assert record.uncompressed_size <= 256 * 1024 + 64 * 1024  # bounded: chunk size + one message
        in_chunks += sum(type(r).__name__ == "Message" for r in breakup_chunk(record, validate_crc=True))
    # the non-seeking reader reads them all from the killed file itself, then meets the torn tail
    decoded = 0
    reader = NonSeekingReader(io.BytesIO(data), validate_crcs=True, decoder_factories=[DecoderFactory()])
    try:
        for _ in reader.iter_decoded_messages(log_time_order=False):
            decoded += 1
    except Exception:  # noqa: BLE001 - whatever the torn last record raises; the count below is the test
        pass
    assert decoded == in_chunks > 0
    log = logread.read_log(temp)
    assert not log.complete and log.summary is None and len(log.steps) > 10
    assert math.isclose(log.steps[-1].metrics["t_s"], log.steps[-1].t_s, abs_tol=1e-9)  # steps are whole
    # the next run into the same folder removes the dead process's temp file
    sc, path = scenario.load(scenario_file)
    rec = recording.Recorder(out / "run.mcap", Episode.build(sc, path, None))
    assert not temp.exists()
    rec.abort("test")  # before any step: nothing to keep
    assert sorted(out.iterdir()) == []


class _Crashing:
    """A planner with a bug: it raises on its first plan (issue 13: such a run left a run.mcap with
    no step under its final name)."""

    def __init__(self, context, **params) -> None:
        pass

    def reset(self, seed: int) -> None:
        pass

    def plan(self, obs):
        raise RuntimeError("a planner bug")


def test_a_run_that_crashes_before_its_first_step_leaves_no_log(tmp_path: Path) -> None:
    from planner.registry import PLANNERS
    from twin import cli

    path = write_scenario(tmp_path, "version: 1\nname: crash\ntimeout_s: 1.0\ngoal: {x: 1.0, y: 0.0}\n")
    out = tmp_path / "out"
    with PLANNERS.registered("test-crashing", _Crashing), pytest.raises(RuntimeError, match="a planner bug"):
        cli.main(["run", str(path), "--planner", "test-crashing", "--out", str(out), "--no-progress"])
    assert not out.exists() or sorted(out.iterdir()) == []


def _chunk_records(data: bytes) -> list[Chunk]:
    chunks = []
    try:
        for record in StreamReader(io.BytesIO(data), emit_chunks=True).records:
            if isinstance(record, Chunk):
                chunks.append(record)
    except EndOfFile:
        pass
    return chunks


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_interrupt_finishes_the_file_and_exits_nonzero(tmp_path: Path, signum: int) -> None:
    out = tmp_path / "out"
    child = _child(tmp_path, out)
    _wait_for_chunks(child, outputs.temp_path(out / "run.mcap", child.pid), 1)
    child.send_signal(signum)
    _, err = child.communicate(timeout=60)
    assert child.returncode == 128 + signum, err.decode()
    assert f"interrupted by {signal.Signals(signum).name}" in err.decode()
    assert sorted(p.name for p in out.iterdir()) == ["run.mcap"]  # no temp left, no metrics.json
    with open(out / "run.mcap", "rb") as f:
        assert make_reader(f).get_summary() is not None  # footer and summary: the seeking reader opens it
    log = logread.read_log(out / "run.mcap")
    assert log.complete and log.summary["termination"] == "aborted"
    assert len(log.steps) > 0 and log.message_counts["/tf"] == len(log.steps)


def test_stale_temps_of_dead_processes_are_removed(tmp_path: Path) -> None:
    final = tmp_path / "run.mcap"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    alive = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        stale, live = outputs.temp_path(final, dead.pid), outputs.temp_path(final, alive.pid)
        other = tmp_path / ".metrics.json.abc123.tmp"  # outputs.write_bytes' temp names: not ours
        for p in (stale, live, other):
            p.write_bytes(b"x")
        assert outputs.clean_stale_temps(final) == [stale]
        assert not stale.exists() and live.exists() and other.exists()
    finally:
        alive.kill()
        alive.wait()


def test_no_log_flag(tmp_path: Path, scenario_file: Path) -> None:
    for flag, expected in ((["--no-log"], []), ([], ["run.mcap"])):
        out = tmp_path / ("off" if flag else "on")
        r = subprocess.run(
            [sys.executable, "-m", "twin.cli", "run", str(scenario_file), "--out", str(out), "--no-progress", *flag],
            cwd=REPO,
            capture_output=True,
            text=True,
            timeout=300,
        )
        assert r.returncode == 0, r.stderr
        assert sorted(p.name for p in out.iterdir()) == sorted(["metrics.json", "scenario.resolved.yaml", *expected])


def _people_markers_as_dicts(view, t: int, previous: set[int], radius_m: float, height_m: float) -> list[dict]:
    """/people as the recorder built it before row layouts, one dict a marker: the bytes to keep."""
    stamp = {"sec": t // 1_000_000_000, "nanosec": t % 1_000_000_000}
    tracked = set(np.asarray(view.observation.people_ids).tolist())
    markers, now = [], set()
    for i in np.flatnonzero(view.people_visible).tolist():
        pid = int(view.people_ids[i])
        now.add(pid)
        x, y = view.people_xy[i].tolist()
        yaw = float(view.people_heading_rad[i])
        markers.append(
            {
                "header": {"stamp": stamp, "frame_id": "world"},
                "ns": "people",
                "id": pid,
                "type": ros_msgs.MARKER_CYLINDER,
                "action": ros_msgs.MARKER_ADD,
                "pose": {
                    "position": {"x": x, "y": y, "z": height_m / 2},
                    "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
                },
                "scale": {"x": 2 * radius_m, "y": 2 * radius_m, "z": height_m},
                "color": {"r": 0.25, "g": 0.45, "b": 0.75, "a": 0.8}
                if pid in tracked
                else {"r": 0.6, "g": 0.6, "b": 0.6, "a": 0.5},
            }
        )
    for pid in sorted(previous - now):
        markers.append({"header": {"stamp": stamp, "frame_id": "world"}, "ns": "people", "id": pid, "action": 2})
    previous.clear()
    previous.update(now)
    return markers


def test_people_markers_and_plans_as_rows_are_the_dicts_bytes(run: Run, tmp_path: Path) -> None:
    from types import SimpleNamespace

    from twin import cdr

    rec = recording.Recorder(tmp_path / "rows.mcap", run.episode)
    written: list[tuple[str, dict]] = []
    rec._write = lambda topic, t, message: written.append((topic, message))  # the messages, not the file
    rng = np.random.default_rng(5)
    ids = np.array([7, 3, 12, 40, 41, 2**31 - 1])
    previous: set[int] = set()
    markers = cdr.encoder("visualization_msgs/MarkerArray")
    for step, visible in enumerate([[1, 1, 1, 0, 1, 1], [0, 1, 1, 1, 0, 1], [0, 0, 0, 0, 0, 0], [1, 1, 0, 0, 0, 0]]):
        t = 1_000_000_000 * step + 37 + step * 999_999_000
        view = SimpleNamespace(
            people_ids=ids,
            people_xy=rng.normal(size=(len(ids), 2)) * 5,
            people_heading_rad=rng.uniform(-7, 7, len(ids)),
            people_visible=np.array(visible, dtype=bool),
            observation=SimpleNamespace(people_ids=ids[rng.uniform(size=len(ids)) < 0.5]),
        )
        ours = markers({"markers": rec._people_markers(view, t)})
        theirs = _people_markers_as_dicts(view, t, previous, rec._person_r, rec._person_h)
        assert ours == markers({"markers": theirs}), step
        plan = np.column_stack([rng.normal(size=(4 + step, 2)), rng.uniform(-4, 4, 4 + step)])
        rec._write_plan(plan, t)
        poses = [
            {
                "header": {"stamp": {"sec": t // 10**9, "nanosec": t % 10**9}, "frame_id": "world"},
                "pose": {
                    "position": {"x": x, "y": y, "z": 0.0},
                    "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)},
                },
            }
            for x, y, yaw in plan.tolist()
        ]
        path = cdr.encoder("nav_msgs/Path")
        topic, message = written.pop()
        assert topic == "/plan" and path(message) == path({"header": message["header"], "poses": poses})
    assert rec.abort("test") is None  # no step written: no file
