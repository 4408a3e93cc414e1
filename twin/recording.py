"""The MCAP log of an episode: a step observer that writes ROS 2 messages.

`Recorder(path, episode)` is a step observer (`Episode.run(step_observers=(recorder,))`); after the
run call `recorder.finish(result)`, or `recorder.abort(reason)` when the run did not end normally.
The file is ROS 2 flavoured MCAP (profile `ros2`, `ros2msg` schemas with the full concatenated
definitions of `twin.ros_msgs`, `cdr` messages encoded by `twin.cdr`, byte for byte as mcap_ros2's
encoder would), so Foxglove, `ros2 bag play` and mcap_ros2 read it. The mcap writer is used directly,
not mcap_ros2's, because that one cannot close a chunk on demand, which the crash-safety policy needs.
Every time in it is SIMULATION time, t = 0 at the start of the episode: log time, publish time and
every header stamp (the libraries' default is the wall clock, so times are always passed).

Topics (frames: `world` fixed, `base_link` the robot's base, `laser` the lidar's scan centre):

- /tf (tf2_msgs/msg/TFMessage), every control step: world -> base_link (3-D pose from the physics),
  base_link -> laser
- /odom (nav_msgs/msg/Odometry), every control step: base pose, measured (v, w) in base_link
- /scan (sensor_msgs/msg/LaserScan), at the lidar rate (steps that took a new scan), frame `laser`
- /people (visualization_msgs/msg/MarkerArray), every control step when the scenario has people: a
  CYLINDER per person on stage (ns `people`, id = dataset id), DELETE for people who left
- /cmd_vel (geometry_msgs/msg/Twist), every control step: the command applied after limits
- /goal (geometry_msgs/msg/PoseStamped), once, at t = 0
- /map (nav_msgs/msg/OccupancyGrid), once, at t = 0, when the scenario has obstacles: the static map
  the planner gets (`twin.staticmap`: 0.05 m cells, 100 occupied, 0 free, origin its lower-left
  corner), on a latched channel (QoS in the channel's `offered_qos_profiles`: transient local, reliable,
  depth 1), as Nav2's map_server publishes it
- /plan (nav_msgs/msg/Path), steps where the planner returned a plan (an empty Path once when it stops)
- /plan/samples (visualization_msgs/msg/MarkerArray), steps with samples: DELETEALL + up to
  `max_samples` LINE_STRIPs (ns `samples`)
- /predictions (visualization_msgs/msg/MarkerArray): DELETEALL + a LINE_STRIP per predicted person
  (ns `predictions`, id = person id)
- /metrics (diagnostic_msgs/msg/DiagnosticArray), every control step, written last in the step:
  status `twin/metrics` (metric terms) and `planner/<name>` (cost terms; its message and level are
  the planner's status, WARN when "stuck")
- /metrics/summary (diagnostic_msgs/msg/DiagnosticArray), once at the end: the episode's metrics.json values

KeyValue values in /metrics are JSON texts (floats written with repr, so `json.loads` gives back
the exact number; `null` where undefined). A metadata record `twin` holds the resolved scenario
JSON, its sha256, the seed, the planner name and parameters, the git revision, the library
versions, and the people bodies' dataset ids in body order (what a re-render needs without the
dataset); a metadata record `twin.result` holds the final metrics when the file is finished.

Files and crashes
-----------------
The log is written to `.<name>.<pid>.tmp` in the output folder and renamed to its final name when
finished (by `finish` or `abort`), so a file under the final name is always complete. Chunks are
at most about `chunk_size_bytes` (uncompressed, zstd-compressed on disk) and are also closed every
`flush_period_s` of simulated time; each closed chunk is written to the file at once (unbuffered)
and fsynced. A run killed with SIGKILL leaves the temp file, whose complete chunks are all readable
with `twin.logread.read_log` (which reports `complete=False`), the one reader for these files.
Stale temp files of processes no longer alive are removed when a Recorder next opens the same final
path. Each write is a `twin.interrupts.deferred()` section, so under `twin.interrupts.raised()` a
SIGINT/SIGTERM becomes `Interrupted` only between writes, and the CLI can still finish the file.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import LIBRARY_IDENTIFIER as MCAP_LIBRARY
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

import planner.api as papi
from twin import cdr, interrupts, provenance, ros_msgs
from twin import scenario as scenario_mod
from twin.episode import Episode, EpisodeResult, StepView
from twin.logread import BASE_FRAME, LASER_FRAME, LOG_FORMAT, METADATA_NAME, RESULT_METADATA_NAME, WORLD_FRAME
from twin.outputs import clean_stale_temps, commit, temp_path

TOPIC_TYPES: dict[str, str] = {
    "/tf": "tf2_msgs/TFMessage",
    "/odom": "nav_msgs/Odometry",
    "/scan": "sensor_msgs/LaserScan",
    "/people": "visualization_msgs/MarkerArray",
    "/cmd_vel": "geometry_msgs/Twist",
    "/goal": "geometry_msgs/PoseStamped",
    "/map": "nav_msgs/OccupancyGrid",
    "/plan": "nav_msgs/Path",
    "/plan/samples": "visualization_msgs/MarkerArray",
    "/predictions": "visualization_msgs/MarkerArray",
    # DiagnosticArray rather than std_msgs/String JSON: named key/value pairs that Foxglove's
    # Diagnostics panels, rqt_robot_monitor and `ros2 topic echo` show as a table, with a level
    # (OK/WARN) that flags collisions, and no JSON parsing needed to read one term.
    "/metrics": "diagnostic_msgs/DiagnosticArray",
    "/metrics/summary": "diagnostic_msgs/DiagnosticArray",
}

# rosbag2's per-channel QoS record (the MCAP "ros2" profile's `offered_qos_profiles`), YAML as Humble's
# and Iron's rosbag2 write it, rmw enums as integers (newer releases write policy names; not checked
# against a real rosbag2 here): /map is latched, reliable and transient local with depth 1, so that
# `ros2 bag play` republishes it as map_server does and a late subscriber (RViz, Nav2) still gets it
_INFINITE = "\n    sec: 9223372036\n    nsec: 854775807"
_LATCHED_QOS = (
    "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n"
    f"  deadline:{_INFINITE}\n  lifespan:{_INFINITE}\n  liveliness: 1\n"
    f"  liveliness_lease_duration:{_INFINITE}\n  avoid_ros_namespace_conventions: false"
)
CHANNEL_METADATA: dict[str, dict[str, str]] = {"/map": {"offered_qos_profiles": _LATCHED_QOS}}
MAP_OCCUPIED, MAP_FREE = 100, 0  # OccupancyGrid cell values (-1 would be unknown; the static map knows every cell)

# Marker colours (r, g, b, a)
_PERSON_TRACKED = {"r": 0.25, "g": 0.45, "b": 0.75, "a": 0.8}
_PERSON_UNTRACKED = {"r": 0.6, "g": 0.6, "b": 0.6, "a": 0.5}
_SAMPLE = {"r": 0.5, "g": 0.5, "b": 0.5, "a": 0.35}
_PREDICTION = {"r": 0.9, "g": 0.5, "b": 0.1, "a": 0.9}
_SAMPLE_WIDTH_M, _PREDICTION_WIDTH_M = 0.01, 0.03
# by tracked 0/1; float32 as ColorRGBA holds them (the same rounding as a dict's floats get)
_PERSON_COLOURS = np.array([[*_PERSON_UNTRACKED.values()], [*_PERSON_TRACKED.values()]], dtype=np.float32)

# the leaves that vary between rows of one message (/people's markers, /plan's poses; `twin.cdr.RowLayout`),
# the rest being each layout's template
_STAMP_PATHS = ["header.stamp.sec", "header.stamp.nanosec", "id"]
_POSE_PATHS = ["pose.position.x", "pose.position.y", "pose.orientation.z", "pose.orientation.w"]
_PERSON_PATHS = [*_STAMP_PATHS, *_POSE_PATHS, *(f"color.{c}" for c in "rgba")]
_NO_ROTATION = {"orientation": {"w": 1.0}}


# --------------------------------------------------------------------------------------------
# The file: an unbuffered stream
# --------------------------------------------------------------------------------------------


class _UnbufferedFile:
    """The binary stream the MCAP writer writes to: each write goes to the OS at once.

    The mcap writer keeps the open chunk in memory and writes a closed chunk (and its message
    indexes) in a few calls; with no user-space buffer here, a closed chunk is in the file as
    soon as the writer returns, whatever happens to this process afterwards.
    """

    def __init__(self, path: Path) -> None:
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._pos = 0

    def write(self, data: bytes | bytearray | memoryview) -> int:
        view = memoryview(data)
        while len(view):
            n = os.write(self._fd, view)
            view = view[n:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass  # nothing is buffered

    def sync(self) -> None:
        os.fsync(self._fd)

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


# --------------------------------------------------------------------------------------------
# Message building
# --------------------------------------------------------------------------------------------


def _stamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nanosec": t_ns % 1_000_000_000}


def _header(t_ns: int, frame: str) -> dict[str, Any]:
    return {"stamp": _stamp(t_ns), "frame_id": frame}


def _stamps(stamp: dict[str, int], n: int) -> tuple[np.ndarray, np.ndarray]:
    """A stamp's sec and nanosec columns for n rows, in Time's own types (int32, uint32)."""
    return np.full(n, stamp["sec"], dtype=np.int32), np.full(n, stamp["nanosec"], dtype=np.uint32)


def _xyz(v: np.ndarray) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _quat_wxyz(q: np.ndarray) -> dict[str, float]:
    """MuJoCo (w, x, y, z) -> ROS (x, y, z, w) field dict."""
    return {"x": float(q[1]), "y": float(q[2]), "z": float(q[3]), "w": float(q[0])}


def _points(xy: np.ndarray, z: float) -> np.ndarray:
    """(..., 3) geometry_msgs/Point rows (x, y, z) of (..., >=2) positions, the form `twin.cdr` writes at
    once; (N, T, 2) paths give N (T, 3) arrays at once."""
    xy = np.asarray(xy, dtype=float)[..., :2]
    return np.concatenate([xy, np.full((*xy.shape[:-1], 1), float(z))], axis=-1)


@functools.cache
def _plan_layout() -> cdr.RowLayout:
    """/plan's poses as a row layout: stamp, position x, y and the heading's quaternion vary."""
    template = {
        "header": {"frame_id": WORLD_FRAME},
        "pose": {"position": {"z": 0.0}, "orientation": {"x": 0.0, "y": 0.0}},
    }
    paths = ["header.stamp.sec", "header.stamp.nanosec", *_POSE_PATHS]
    return cdr.RowLayout("geometry_msgs/PoseStamped", template, paths)


def _yaw_quats(yaw: list[float]) -> np.ndarray:
    """(2, N): the z and w of each yaw's quaternion about +z. math's sin and cos, one value at a time:
    numpy's vectorised ones may differ from them in the last bit, which would change the log's bytes."""
    return np.array([[math.sin(h / 2) for h in yaw], [math.cos(h / 2) for h in yaw]])


@functools.cache
def _people_layouts(radius_m: float, height_m: float) -> tuple[cdr.RowLayout, cdr.RowLayout]:
    """The /people markers as row layouts: a person's CYLINDER, and the DELETE of one who left."""
    header = {"frame_id": WORLD_FRAME}
    person = {
        "header": header,
        "ns": "people",
        "type": ros_msgs.MARKER_CYLINDER,
        "action": ros_msgs.MARKER_ADD,
        "pose": {"position": {"z": height_m / 2}, "orientation": {"x": 0.0, "y": 0.0}},
        "scale": {"x": 2 * radius_m, "y": 2 * radius_m, "z": height_m},
    }
    gone = {"header": header, "ns": "people", "action": ros_msgs.MARKER_DELETE}
    marker = "visualization_msgs/Marker"
    return cdr.RowLayout(marker, person, _PERSON_PATHS), cdr.RowLayout(marker, gone, _STAMP_PATHS)


def _occupancy_grid(grid: papi.OccupancyGrid, t_ns: int) -> dict[str, Any]:
    """nav_msgs/OccupancyGrid of the static map: row-major from cell (0, 0) at the origin, rows along +y,
    as `planner.api.OccupancyGrid` stores it; 100 occupied, 0 free."""
    occupied = np.asarray(grid.occupied, dtype=bool)
    rows, cols = occupied.shape
    origin = np.asarray(grid.origin_xy, dtype=float)
    return {
        "header": _header(t_ns, WORLD_FRAME),
        "info": {
            "map_load_time": _stamp(t_ns),
            "resolution": float(grid.resolution_m),
            "width": int(cols),
            "height": int(rows),
            "origin": {"position": {"x": float(origin[0]), "y": float(origin[1]), "z": 0.0}},
        },
        "data": np.where(occupied, MAP_OCCUPIED, MAP_FREE).astype(np.int8).ravel(),
    }


def _json(value: Any) -> str:
    # json.dumps' own texts for the common values (repr of a finite float, of an int), without its
    # per-call setup; anything else goes to it
    kind = type(value)
    if kind is float and math.isfinite(value):
        return float.__repr__(value)
    if kind is bool or value is None:
        return "null" if value is None else "true" if value else "false"
    if kind is int:
        return int.__repr__(value)
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    return json.dumps(value)


def _key_values(values: dict[str, Any]) -> list[dict[str, str]]:
    return [{"key": k, "value": _json(v)} for k, v in values.items()]


def _planner_params(planner: Any) -> Any:
    params = getattr(planner, "params", None)
    if dataclasses.is_dataclass(params) and not isinstance(params, type):
        return dataclasses.asdict(params)
    return None


# --------------------------------------------------------------------------------------------
# The recorder
# --------------------------------------------------------------------------------------------


class Recorder:
    """Step observer that writes the episode to an MCAP file (see the module docstring).

    path: the final file name (e.g. out/run.mcap). chunk_size_bytes: the uncompressed size at
    which a chunk is closed (a chunk can exceed it by one message). flush_period_s: simulated
    seconds after which the open chunk is closed anyway, so a SIGKILL loses at most that much.
    max_samples: at most this many of PlanInfo.samples_world go to /plan/samples (evenly
    spaced, so the spread stays visible; benchmarks/recording.py measures what they cost).
    fsync: fsync after each closed chunk (False only for benchmarks of the encoding itself).

    Run the episode inside `twin.interrupts.raised()` (as `twin run` does) so that Ctrl-C cannot cut a
    write in half; then call `abort` from the handler of `Interrupted`.
    """

    def __init__(
        self,
        path: Path,
        episode: Episode,
        *,
        chunk_size_bytes: int = 256 * 1024,
        flush_period_s: float = 1.0,
        max_samples: int = 16,
        fsync: bool = True,
    ) -> None:
        if chunk_size_bytes < 1024:
            raise ValueError(f"chunk_size_bytes must be >= 1024, got {chunk_size_bytes}")
        if not (flush_period_s > 0 and math.isfinite(flush_period_s)):
            raise ValueError(f"flush_period_s must be a finite number > 0, got {flush_period_s}")
        if max_samples < 0:
            raise ValueError(f"max_samples must be >= 0, got {max_samples}")
        sc = episode.scenario
        self.path = Path(path)
        self._episode = episode
        self._max_samples = max_samples
        self._fsync = fsync
        self._flush_period_ns = round(flush_period_s * 1e9)
        self._lidar_every = sc.lidar_every
        self._goal = (sc.goal.x, sc.goal.y)
        self._person_r = sc.people.radius_m if sc.people is not None else scenario_mod.PERSON_RADIUS_M
        self._person_h = sc.people.height_m if sc.people is not None else 1.7
        self._has_people = len(episode.people_ids) > 0
        self._person_rows, self._gone_rows = _people_layouts(self._person_r, self._person_h)
        world = episode.world
        self._data, self._base = world.data, world.base_body
        laser_pos, laser_quat = episode.lidar.position_in_base_m, episode.lidar.quat_in_base_wxyz
        self._laser_tf = {"translation": _xyz(laser_pos), "rotation": _quat_wxyz(laser_quat)}
        lidar = episode.lidar
        n = lidar.config.beams
        self._scan_static = {
            "angle_min": lidar.angle_min_rad,
            "angle_max": lidar.angle_min_rad + (n - 1) * lidar.angle_increment_rad,
            "angle_increment": lidar.angle_increment_rad,
            # all beams of a scan are cast at one instant in the twin: no motion to de-skew
            "time_increment": 0.0,
            "scan_time": 1.0 / lidar.config.rate_hz,
            "range_min": lidar.config.range_min_m,
            "range_max": lidar.config.range_max_m,
        }
        self._planner_name = getattr(episode.planner, "name", sc.planner.name)

        self.path.parent.mkdir(parents=True, exist_ok=True)
        clean_stale_temps(self.path)
        self.temp = temp_path(self.path)
        self._file = _UnbufferedFile(self.temp)
        self._writer = McapWriter(self._file, chunk_size=chunk_size_bytes, compression=CompressionType.ZSTD)
        self._schemas: dict[str, tuple[int, Callable[[Any], bytes]]] = {}
        self._channels: dict[str, int] = {}
        self._sequence: dict[str, int] = {}
        self._previous_people: set[int] = set()
        self._had = {"/plan": False, "/plan/samples": False, "/predictions": False}
        self._last_t_ns = 0
        self._steps = 0  # control steps written
        self._last_flush_ns = 0
        self._synced = 0
        self._done = False
        with interrupts.deferred():
            self._writer.start(profile="ros2", library=f"{MCAP_LIBRARY} locobot-twin ({LOG_FORMAT})")
            self._writer.add_metadata(METADATA_NAME, self._metadata(episode, laser_pos, laser_quat))
            self._sync()

    # -- the observer ------------------------------------------------------------------------

    def __call__(self, view: StepView) -> None:
        if self._done:
            raise RuntimeError(f"{self.path}: the recorder was already finished; build a new one per episode")
        with interrupts.deferred():
            self._write_step(view)
            self._steps += 1
            if self._last_t_ns - self._last_flush_ns >= self._flush_period_ns:
                self._writer.flush()  # close the open chunk: a kill now loses nothing written so far
                self._last_flush_ns = self._last_t_ns
            self._sync()

    def finish(self, result: EpisodeResult) -> Path:
        """Write the summary, the footer, and move the file to its final name; returns that name."""
        return self._close(dict(result.metrics), "complete")

    def abort(self, reason: str) -> Path | None:
        """End the log of a run that did not finish (interrupt, error): the episode so far, its
        running metrics with termination "aborted", a footer, under the final name. Returns the
        final name, or None when the file could not be finished (the temp file is then left) or
        when no control step was written: a log without a step holds nothing to replay or render,
        so it is removed rather than left under the final name to look like a run."""
        if self._done:
            return None
        if self._steps == 0:
            self._file.close()
            self._done = True
            self.temp.unlink(missing_ok=True)
            return None
        summary = dict(self._episode.metrics.summary())
        summary.update(termination="aborted", error=reason)
        try:
            return self._close(summary, f"aborted: {reason}")
        except Exception:
            self._file.close()
            self._done = True
            return None

    # -- internals ---------------------------------------------------------------------------

    def _close(self, summary: dict[str, Any], status: str) -> Path:
        if self._done:
            raise RuntimeError(f"{self.path}: the recorder was already finished")
        with interrupts.deferred():
            t = self._last_t_ns
            level = ros_msgs.DIAGNOSTIC_OK if status == "complete" else ros_msgs.DIAGNOSTIC_WARN
            self._write(
                "/metrics/summary",
                t,
                {
                    "header": _header(t, WORLD_FRAME),
                    "status": [
                        {
                            "level": level,
                            "name": "twin/summary",
                            "message": str(summary.get("termination")),
                            "hardware_id": self._episode.scenario.name,
                            "values": _key_values(summary),
                        }
                    ],
                },
            )
            self._writer.add_metadata(RESULT_METADATA_NAME, {"status": status, "metrics_json": json.dumps(summary)})
            self._writer.finish()
            self._file.sync()
            self._file.close()
            self._done = True
            commit(self.temp, self.path)  # fsyncs the folder's entry too
        return self.path

    def _sync(self) -> None:
        # a chunk (or the header) reached the file since the last call: make it durable
        if self._fsync and self._file.tell() != self._synced:
            self._file.sync()
        self._synced = self._file.tell()

    def _write(self, topic: str, t_ns: int, message: dict[str, Any]) -> None:
        type_name = TOPIC_TYPES[topic]
        if type_name not in self._schemas:
            name, text = ros_msgs.schema_name(type_name), ros_msgs.full_text(type_name)
            schema_id = self._writer.register_schema(name, SchemaEncoding.ROS2, text.encode())
            self._schemas[type_name] = (schema_id, cdr.encoder(type_name))
        schema_id, encode = self._schemas[type_name]
        if topic not in self._channels:
            self._channels[topic] = self._writer.register_channel(
                topic, MessageEncoding.CDR, schema_id, CHANNEL_METADATA.get(topic, {})
            )
            self._sequence[topic] = 0
        self._writer.add_message(
            self._channels[topic],
            log_time=t_ns,
            data=encode(message),
            publish_time=t_ns,
            sequence=self._sequence[topic],
        )
        self._sequence[topic] += 1

    def _write_step(self, view: StepView) -> None:
        t = round(view.t_s * 1e9)
        self._last_t_ns = t
        obs, info = view.observation, view.info
        # the loop refreshes kinematics before observers run, so xpos/xquat are this instant's
        base_pos = self._data.xpos[self._base]
        base_quat = self._data.xquat[self._base]
        if view.step == 0:
            self._write(
                "/goal",
                t,
                {
                    "header": _header(t, WORLD_FRAME),
                    "pose": {"position": {"x": float(self._goal[0]), "y": float(self._goal[1]), "z": 0.0}},
                },
            )
            if obs.static_map is not None:
                self._write("/map", t, _occupancy_grid(obs.static_map, t))
        self._write(
            "/tf",
            t,
            {
                "transforms": [
                    {
                        "header": _header(t, WORLD_FRAME),
                        "child_frame_id": BASE_FRAME,
                        "transform": {"translation": _xyz(base_pos), "rotation": _quat_wxyz(base_quat)},
                    },
                    {"header": _header(t, BASE_FRAME), "child_frame_id": LASER_FRAME, "transform": self._laser_tf},
                ]
            },
        )
        self._write(
            "/odom",
            t,
            {
                "header": _header(t, WORLD_FRAME),
                "child_frame_id": BASE_FRAME,
                "pose": {"pose": {"position": _xyz(base_pos), "orientation": _quat_wxyz(base_quat)}},
                "twist": {"twist": {"linear": {"x": float(obs.velocity[0])}, "angular": {"z": float(obs.velocity[1])}}},
            },
        )
        if view.step % self._lidar_every == 0:
            # float32 as LaserScan defines; +inf (no return) and -inf (too close) survive the cast
            self._write(
                "/scan",
                t,
                {
                    "header": _header(t, LASER_FRAME),
                    **self._scan_static,
                    "ranges": np.asarray(obs.scan_ranges_m, dtype=np.float32),
                },
            )
        if self._has_people:
            self._write("/people", t, {"markers": self._people_markers(view, t)})
        self._write(
            "/cmd_vel", t, {"linear": {"x": float(view.command.v_mps)}, "angular": {"z": float(view.command.w_radps)}}
        )
        self._write_plan(info.plan_world, t)
        self._write_strips(
            "/plan/samples", "samples", self._subset(info.samples_world), None, t, _SAMPLE, _SAMPLE_WIDTH_M
        )
        self._write_strips(
            "/predictions",
            "predictions",
            info.predictions_world,
            info.prediction_ids,
            t,
            _PREDICTION,
            _PREDICTION_WIDTH_M,
        )
        self._write("/metrics", t, self._metrics(view, t))

    def _people_markers(self, view: StepView, t: int) -> list[cdr.Rows]:
        """A CYLINDER per person on stage, in body order, then a DELETE per person who left, by id."""
        visible = np.flatnonzero(view.people_visible)
        ids = view.people_ids[visible]
        n = len(ids)
        stamp = _stamp(t)
        quat = _yaw_quats(view.people_heading_rad[visible].tolist())
        id_list = ids.tolist()
        tracked = set(np.asarray(view.observation.people_ids).tolist())
        colour = _PERSON_COLOURS.T[:, np.array([pid in tracked for pid in id_list], dtype=np.intp)]
        xy = np.ascontiguousarray(view.people_xy[visible].T)
        markers = [self._person_rows.rows([*_stamps(stamp, n), ids, *xy, *quat, *colour])]
        now = set(id_list)
        gone = sorted(self._previous_people - now)
        if gone:
            markers.append(self._gone_rows.rows([*_stamps(stamp, len(gone)), gone]))
        self._previous_people = now
        return markers

    def _subset(self, samples: np.ndarray | None) -> np.ndarray | None:
        if samples is None or self._max_samples == 0:
            return None
        k = len(samples)
        if k <= self._max_samples:
            return samples
        return samples[np.unique(np.linspace(0, k - 1, self._max_samples).round().astype(int))]

    def _write_plan(self, plan: np.ndarray | None, t: int) -> None:
        if plan is None:
            if self._had["/plan"]:  # an empty path clears the display once
                self._write("/plan", t, {"header": _header(t, WORLD_FRAME), "poses": []})
            self._had["/plan"] = False
            return
        self._had["/plan"] = True
        x, y, yaw = np.asarray(plan, dtype=float)[:, :3].T
        stamp = _stamp(t)
        poses = _plan_layout().rows([*_stamps(stamp, len(x)), x, y, *_yaw_quats(yaw.tolist())])
        self._write("/plan", t, {"header": _header(t, WORLD_FRAME), "poses": [poses]})

    def _write_strips(
        self,
        topic: str,
        ns: str,
        paths: np.ndarray | None,
        ids: np.ndarray | None,
        t: int,
        color: dict[str, float],
        width_m: float,
    ) -> None:
        """DELETEALL then one LINE_STRIP per path (N, T', >=2); ids default to 0..N-1."""
        if paths is None:
            if self._had[topic]:
                self._write(
                    topic,
                    t,
                    {"markers": [{"header": _header(t, WORLD_FRAME), "ns": ns, "action": ros_msgs.MARKER_DELETEALL}]},
                )
            self._had[topic] = False
            return
        self._had[topic] = True
        ids_list = np.arange(len(paths)).tolist() if ids is None else np.asarray(ids).tolist()
        header = _header(t, WORLD_FRAME)  # one for all: the encoder only reads the dicts
        scale = {"x": width_m}
        markers = [{"header": header, "ns": ns, "action": ros_msgs.MARKER_DELETEALL}]
        for pid, points in zip(ids_list, _points(paths, 0.0)):
            markers.append(
                {
                    "header": header,
                    "ns": ns,
                    "id": int(pid),
                    "type": ros_msgs.MARKER_LINE_STRIP,
                    "action": ros_msgs.MARKER_ADD,
                    "pose": _NO_ROTATION,
                    "scale": scale,
                    "color": color,
                    "points": points,
                }
            )
        self._write(topic, t, {"markers": markers})

    def _metrics(self, view: StepView, t: int) -> dict[str, Any]:
        m = self._episode.metrics  # running state, updated for this step before observers run
        xy = view.observation.pose_world[:2]
        visible = np.asarray(view.people_visible, dtype=bool)
        nearest = float(np.min(np.linalg.norm(view.people_xy[visible] - xy, axis=1))) if visible.any() else None
        terms = {
            "t_s": view.t_s,
            "goal_distance_m": float(np.hypot(xy[0] - self._goal[0], xy[1] - self._goal[1])),
            "nearest_person_m": nearest,
            "min_person_distance_m": None if math.isinf(m.min_person_distance_m) else m.min_person_distance_m,
            "path_length_m": m.path_length_m,
            "people_on_stage": int(visible.sum()),
            "people_tracked": int(len(view.observation.people_ids)),
            "collision_021": m.first_collision_021_s is not None,
            "collision_031": m.first_collision_031_s is not None,
            "person_contact": m.first_person_contact_s is not None,
            "obstacle_contact": m.first_obstacle_contact_s is not None,
            "termination": m.termination,
        }
        flagged = terms["collision_021"] or terms["person_contact"] or terms["obstacle_contact"]
        level = ros_msgs.DIAGNOSTIC_WARN if flagged else ros_msgs.DIAGNOSTIC_OK
        costs = dict(view.info.cost_terms)
        name = self._episode.scenario.name
        return {
            "header": _header(t, WORLD_FRAME),
            "status": [
                {
                    "level": level,
                    "name": "twin/metrics",
                    "message": m.termination or "running",
                    "hardware_id": name,
                    "values": _key_values(terms),
                },
                # the planner's own word on its progress: "ok", or e.g. "stuck: <reason>" at level WARN
                {
                    "level": ros_msgs.DIAGNOSTIC_OK if view.info.status == papi.STATUS_OK else ros_msgs.DIAGNOSTIC_WARN,
                    "name": f"planner/{self._planner_name}",
                    "hardware_id": name,
                    "values": _key_values(costs),
                    "message": view.info.status + (f": {view.info.reason}" if view.info.reason else ""),
                },
            ],
        }

    def _metadata(self, episode: Episode, laser_pos: np.ndarray, laser_quat: np.ndarray) -> dict[str, str]:
        sc = episode.scenario
        origin = provenance.provenance()
        meta = {
            "format": LOG_FORMAT,
            "scenario_json": sc.canonical_json(),
            "scenario_sha256": sc.sha256(),
            "scenario_name": sc.name,
            "seed": str(sc.seed),
            "planner_name": sc.planner.name,
            "planner_params_json": json.dumps(sc.planner.params, sort_keys=True),
            "planner_resolved_params_json": json.dumps(_planner_params(episode.planner), sort_keys=True),
            "git_revision": origin["git_revision"],
            "people_count": str(len(episode.people_ids)),
            "people_ids_json": json.dumps([int(i) for i in episode.people_ids]),
            "laser_in_base_json": json.dumps(
                {"position_m": laser_pos.tolist(), "orientation_xyzw": [*laser_quat[1:].tolist(), float(laser_quat[0])]}
            ),
            "scan_angles_json": json.dumps(
                {
                    "angle_min_rad": self._scan_static["angle_min"],
                    "angle_increment_rad": self._scan_static["angle_increment"],
                    "beams": episode.lidar.config.beams,
                }
            ),
            "time": "simulation time: log, publish and header times are ns since the episode start",
            "recorder_json": json.dumps(
                {"max_samples": self._max_samples, "flush_period_s": self._flush_period_ns / 1e9}
            ),
        }
        meta.update({f"version.{k}": v for k, v in origin["versions"].items()})
        return meta
