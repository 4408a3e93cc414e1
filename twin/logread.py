"""Reading a twin log back: `read_log(path) -> LogContents`, one `StepRecord` per control step.

The stable way to read a run's `run.mcap`, complete or a killed run's temp file (`complete=False`);
`twin render` and the tests use it. The file's layout (topics, frames, metadata) is described in
`twin.recording`, which writes it. Only the records in the file's complete prefix are read (the
framing is walked first, so a torn last chunk is never decoded), and of an incomplete file only
the steps whose /metrics message was read are returned: it is each step's last message, so those
steps are whole.
"""

from __future__ import annotations

import io
import json
import math
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import EndOfFile
from mcap.opcode import Opcode
from mcap.records import Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap_ros2.decoder import DecoderFactory

from twin import ros_msgs
from twin.scenario import Scenario

LOG_FORMAT = "locobot-twin-log/1"
METADATA_NAME = "twin"
RESULT_METADATA_NAME = "twin.result"
WORLD_FRAME, BASE_FRAME, LASER_FRAME = "world", "base_link", "laser"
_MAGIC = b"\x89MCAP0\r\n"


@dataclass(frozen=True)
class StepRecord:
    """One control step as logged; world frame, SI units. Which topic each field comes from is noted."""

    t_s: float  # simulation time, s
    t_ns: int  # the same, as logged (ns)
    position_m: np.ndarray  # (3,) base_link origin in world (/tf)
    orientation_xyzw: np.ndarray  # (4,) base_link orientation quaternion, ROS order (/tf)
    yaw_rad: float  # heading of base_link's x axis
    velocity: np.ndarray  # (2,) measured v_mps, w_radps (/odom); NaN where missing
    command: np.ndarray  # (2,) applied v_mps, w_radps (/cmd_vel); NaN where missing
    people_ids: np.ndarray  # (H,) int64 dataset ids of the people on stage (/people)
    people_xy: np.ndarray  # (H, 2)
    people_yaw_rad: np.ndarray  # (H,)
    plan: np.ndarray | None  # (T', 3) x, y, yaw of the chosen plan (/plan)
    samples_xy: np.ndarray | None  # (K, T', 2), K <= the recorder's max_samples (/plan/samples)
    predictions_xy: np.ndarray | None  # (H', T', 2) predicted people positions (/predictions)
    prediction_ids: np.ndarray | None  # (H',) int64
    scan_ranges_m: np.ndarray | None  # (R,) float32, the latest scan at or before this step (/scan)
    scan_is_new: bool  # True when that scan was taken at this step
    metrics: dict[str, object]  # the step's `twin/metrics` values (decoded JSON)
    cost_terms: dict[str, float]  # the planner's cost terms at this step
    planner_status: str  # the planner's PlanInfo status at this step, with its reason: "ok", "stuck: ..."


@dataclass(frozen=True)
class LogContents:
    """Everything `read_log` decodes from a log."""

    path: Path
    complete: bool  # footer present; False for a killed run's temp file
    metadata: dict[str, str]  # the `twin` metadata record, verbatim
    scenario_json: str  # Scenario.canonical_json() of the run
    people_ids: np.ndarray  # (P,) int64 dataset ids of the people bodies, body order
    goal_xy: np.ndarray  # (2,)
    laser_position_m: np.ndarray  # (3,) laser frame origin in base_link
    laser_orientation_xyzw: np.ndarray  # (4,) laser frame orientation in base_link
    scan_angles_rad: np.ndarray  # (R,) beam angles in the laser frame
    steps: tuple[StepRecord, ...]  # in time order
    summary: dict[str, object] | None  # final metrics (/metrics/summary); None if killed
    message_counts: dict[str, int]  # topic -> messages read

    def scenario(self) -> Scenario:
        """The scenario the run used (validated again from the stored canonical JSON). A log written
        before `people.body` existed replayed capsules, which the field's default no longer is."""
        doc = json.loads(self.scenario_json)
        if doc.get("people") is not None and "body" not in doc["people"]:
            doc["people"]["body"] = "capsule"
        return Scenario.model_validate_json(json.dumps(doc))


class LogError(ValueError):
    """The file is not a twin log, or is damaged beyond its complete records."""


def complete_prefix(path: Path) -> tuple[int, bool]:
    """Bytes of `path` made of whole MCAP records, and whether the footer is among them.

    Walks the record framing (opcode, u64 length) without decoding; for a file whose writer was
    killed this is where the last complete record (usually a chunk) ends.
    """
    size = path.stat().st_size
    with open(path, "rb") as f:
        if f.read(len(_MAGIC)) != _MAGIC:
            raise LogError(f"{path}: not an MCAP file (bad magic); is it a twin run.mcap?")
        pos = len(_MAGIC)
        while pos + 9 <= size:
            f.seek(pos)
            opcode, length = struct.unpack("<BQ", f.read(9))
            end = pos + 9 + length
            if end > size:
                break
            pos = end
            if opcode == Opcode.FOOTER:
                return (pos + len(_MAGIC), True) if size >= pos + len(_MAGIC) else (pos, False)
    return pos, False


class _Prefix(io.RawIOBase):
    """A read-only view of the first `limit` bytes of a file (for the non-seeking reader)."""

    def __init__(self, f: io.BufferedReader, limit: int) -> None:
        self._f, self._left = f, limit

    def readable(self) -> bool:
        return True

    def readinto(self, b: Any) -> int:
        n = min(len(b), self._left)
        if n <= 0:
            return 0
        data = self._f.read(n)
        b[: len(data)] = data
        self._left -= len(data)
        return len(data)


def iter_records(path: Path) -> tuple[bool, Iterator[Any]]:
    """(complete, records): every MCAP record in the file's complete prefix, chunks broken up."""
    limit, complete = complete_prefix(path)

    def records() -> Iterator[Any]:
        with open(path, "rb") as f:
            reader = StreamReader(io.BufferedReader(_Prefix(f, limit)), validate_crcs=True)
            try:
                yield from reader.records
            except EndOfFile:
                if complete:
                    raise

    return complete, records()


def read_log(path: Path | str) -> LogContents:
    """Decode a twin log (complete, or a killed run's temp file) into per-step records."""
    path = Path(path)
    complete, records = iter_records(path)
    factory = DecoderFactory()
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    decoders: dict[int, Callable[[bytes], Any]] = {}
    metadata: dict[str, str] | None = None
    by_topic: dict[str, list[tuple[int, Any]]] = {}
    for record in records:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel):
            channels[record.id] = record
            decoders[record.id] = factory.decoder_for(record.message_encoding, schemas.get(record.schema_id))
        elif isinstance(record, Metadata) and record.name == METADATA_NAME:
            metadata = dict(record.metadata)
        elif isinstance(record, Message):
            channel = channels[record.channel_id]
            decode = decoders[record.channel_id]
            if decode is None:
                raise LogError(f"{path}: topic {channel.topic} is not CDR with a ros2msg schema")
            by_topic.setdefault(channel.topic, []).append((record.log_time, decode(record.data)))
    if metadata is None or metadata.get("format") != LOG_FORMAT:
        raise LogError(
            f"{path}: no '{METADATA_NAME}' metadata of format {LOG_FORMAT}; not a twin log "
            "(or a file killed before its first write)"
        )
    steps = _assemble(by_topic)
    summary = None
    if by_topic.get("/metrics/summary"):
        summary = _values(by_topic["/metrics/summary"][-1][1].status[0].values)
    laser = json.loads(metadata["laser_in_base_json"])
    scan = json.loads(metadata["scan_angles_json"])
    scenario = json.loads(metadata["scenario_json"])
    return LogContents(
        path=path,
        complete=complete,
        metadata=metadata,
        scenario_json=metadata["scenario_json"],
        people_ids=np.array(json.loads(metadata["people_ids_json"]), dtype=np.int64),
        goal_xy=np.array([scenario["goal"]["x"], scenario["goal"]["y"]], dtype=float),
        laser_position_m=np.array(laser["position_m"]),
        laser_orientation_xyzw=np.array(laser["orientation_xyzw"]),
        scan_angles_rad=scan["angle_min_rad"] + scan["angle_increment_rad"] * np.arange(scan["beams"]),
        steps=tuple(steps),
        summary=summary,
        message_counts={topic: len(msgs) for topic, msgs in sorted(by_topic.items())},
    )


def _values(key_values: list[Any]) -> dict[str, object]:
    return {kv.key: json.loads(kv.value) for kv in key_values}


def _yaw(q: Any) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def _assemble(by_topic: dict[str, list[tuple[int, Any]]]) -> list[StepRecord]:
    def at(topic: str) -> dict[int, Any]:
        return dict(by_topic.get(topic, []))

    tf, odom, cmd, people = at("/tf"), at("/odom"), at("/cmd_vel"), at("/people")
    plan, samples, predictions, scans = at("/plan"), at("/plan/samples"), at("/predictions"), at("/scan")
    steps = []
    latest_scan = None
    for t_ns, metrics_msg in by_topic.get("/metrics", []):
        if t_ns not in tf:
            continue
        base = next(tr for tr in tf[t_ns].transforms if tr.child_frame_id == BASE_FRAME).transform
        p, q = base.translation, base.rotation
        tw = odom[t_ns].twist.twist if t_ns in odom else None
        c = cmd.get(t_ns)
        adds = [m for m in people[t_ns].markers if m.action == ros_msgs.MARKER_ADD] if t_ns in people else []
        scan_new = t_ns in scans
        if scan_new:
            latest_scan = np.array(scans[t_ns].ranges, dtype=np.float32)
            latest_scan.flags.writeable = False
        pl = plan.get(t_ns)
        status = {s.name: s for s in metrics_msg.status}
        costs = next((s for name, s in status.items() if name.startswith("planner/")), None)
        pred_strips = _strips(predictions.get(t_ns))
        steps.append(
            StepRecord(
                t_s=t_ns / 1e9,
                t_ns=t_ns,
                position_m=np.array([p.x, p.y, p.z]),
                orientation_xyzw=np.array([q.x, q.y, q.z, q.w]),
                yaw_rad=_yaw(q),
                velocity=np.array([tw.linear.x, tw.angular.z]) if tw is not None else np.full(2, np.nan),
                command=np.array([c.linear.x, c.angular.z]) if c is not None else np.full(2, np.nan),
                people_ids=np.array([m.id for m in adds], dtype=np.int64),
                people_xy=np.array([[m.pose.position.x, m.pose.position.y] for m in adds], dtype=float).reshape(-1, 2),
                people_yaw_rad=np.array([_yaw(m.pose.orientation) for m in adds], dtype=float),
                plan=(
                    np.array([[ps.pose.position.x, ps.pose.position.y, _yaw(ps.pose.orientation)] for ps in pl.poses])
                    if pl is not None and pl.poses
                    else None
                ),
                samples_xy=_strips(samples.get(t_ns))[1],
                predictions_xy=pred_strips[1],
                prediction_ids=pred_strips[0],
                scan_ranges_m=latest_scan,
                scan_is_new=scan_new,
                metrics=_values(status["twin/metrics"].values) if "twin/metrics" in status else {},
                cost_terms=_values(costs.values) if costs is not None else {},
                planner_status=costs.message if costs is not None else "",
            )
        )
    return steps


def _strips(msg: Any) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(ids (N,), points (N, T', 2)) of a MarkerArray's LINE_STRIPs, or (None, None)."""
    if msg is None:
        return None, None
    strips = [m for m in msg.markers if m.action == ros_msgs.MARKER_ADD and m.type == ros_msgs.MARKER_LINE_STRIP]
    if not strips:
        return None, None
    ids = np.array([m.id for m in strips], dtype=np.int64)
    pts = np.array([[[pt.x, pt.y] for pt in m.points] for m in strips], dtype=float)
    return ids, pts
