"""Scenario files: the schema, loading with file:line:column errors, and path resolution.

A scenario is data (YAML under `scenarios/`), validated once at the edge into frozen pydantic
models; nothing downstream re-reads files or checks types. This module imports no MuJoCo, so
tools and tests can check scenario files without a simulator (ARCHITECTURE.md boundaries).

Every number has its unit in its name where it could be ambiguous; defaults are documented on
the fields and printed by `twin schema`.
"""

from __future__ import annotations

import functools
import hashlib
import json
import math
import os
import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator, model_validator

import planner.api as papi
from planner import tracks
from twin import names, yamlsrc

SCHEMA_VERSION = 1
NAME_MAX = 100
MEMORY_MB_MAX = 16384
_NAME = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")


class ScenarioError(ValueError):
    """One or more problems in a scenario file; each line is `file:line:column: field: message`."""

    def __init__(self, problems: list[str]) -> None:
        self.problems = problems
        super().__init__("\n".join(problems))


class GoalOutOfReach(ScenarioError):
    """The goal lies where the robot cannot come within its tolerance among obstacles that files add
    (`twin.scenes.resolve`)."""


class _Model(BaseModel):
    # strict: no silent coercion ("3" is not a number, "no" is not a boolean); frozen: validated
    # once, never changed; extra="forbid": a misspelt key is an error, not a silently ignored one.
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, allow_inf_nan=False)


Finite = Annotated[float, Field(allow_inf_nan=False)]
Point = tuple[Finite, Finite]


class Pose2D(_Model):
    """A planar pose in the world frame."""

    x: Finite = Field(0.0, description="m")
    y: Finite = Field(0.0, description="m")
    yaw_rad: Finite = Field(0.0, description="heading, counter-clockwise from +x")


class Physics(_Model):
    timestep_s: float = Field(0.002, gt=0, le=0.05, description="MuJoCo timestep")
    control_period_s: float = Field(
        0.1, gt=0, le=2.0, description="planner/command period; an integer multiple of the timestep"
    )
    memory_mb: int = Field(
        64, ge=1, le=MEMORY_MB_MAX, description="MuJoCo arena for contacts and constraints (<size memory>)"
    )

    @model_validator(mode="after")
    def _integer_ratio(self) -> Physics:
        ratio = self.control_period_s / self.timestep_s
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise ValueError(
                f"control_period_s / timestep_s = {ratio:.6g} is not an integer; "
                f"choose e.g. control_period_s = {max(1, round(ratio)) * self.timestep_s:g}"
            )
        return self

    @property
    def substeps(self) -> int:
        return int(round(self.control_period_s / self.timestep_s))


_LIMITS, _MAX = papi.RobotLimits(), papi.LOCOBOT_MAX_LIMITS


class Limits(_Model):
    """Robot limits: `planner.api.RobotLimits` as a schema (its defaults, the paper's LoCoBot limits),
    bounded by `planner.api.LOCOBOT_MAX_LIMITS`."""

    v_min_mps: Finite = Field(
        _LIMITS.v_min_mps, ge=_MAX.v_min_mps, le=0.0, description="<= 0: the robot must be able to stop"
    )
    v_max_mps: float = Field(
        _LIMITS.v_max_mps, gt=0, le=_MAX.v_max_mps, description=f"hardware maximum {_MAX.v_max_mps} m/s"
    )
    w_max_radps: float = Field(
        _LIMITS.w_max_radps, gt=0, le=_MAX.w_max_radps, description=f"hardware maximum {_MAX.w_max_radps} rad/s"
    )
    a_max_mps2: float = Field(_LIMITS.a_max_mps2, gt=0, le=_MAX.a_max_mps2)
    alpha_max_radps2: float = Field(_LIMITS.alpha_max_radps2, gt=0, le=_MAX.alpha_max_radps2)

    def robot_limits(self) -> papi.RobotLimits:
        """These limits as the planners and `DiffDrive` take them."""
        return papi.RobotLimits(**self.model_dump())


class RobotStart(Pose2D):
    """Where the robot starts, and how fast: it starts moving at (v_mps, w_radps), wheels turning to match."""

    v_mps: Finite = Field(0.0, description="forward speed at t = 0, within robot.limits")
    w_radps: Finite = Field(0.0, description="yaw rate at t = 0, within robot.limits")


class Robot(_Model):
    start: RobotStart = Field(default_factory=RobotStart)
    limits: Limits = Field(default_factory=Limits)


class Goal(_Model):
    x: Finite = Field(description="m")
    y: Finite = Field(description="m")
    tolerance_m: float = Field(0.3, gt=0, le=5.0, description="success when the base centre is this close")


# People's defaults, also what observations and metrics use in a scene with nobody replayed.
PERSON_RADIUS_M = 0.2
HISTORY_STEPS = 8
HISTORY_DT_S = tracks.STEP_S  # the benchmark's step, which the learned predictors were trained on


class People(_Model):
    """Replayed people: a dataset file (under the data directory) or a file next to the scenario."""

    dataset: str | tuple[str, ...] | None = Field(
        None,
        description=(
            "path relative to the data directory (--data-dir or TWIN_DATA), inside it (no '..', not absolute); "
            "a list of such paths replays those recordings together on one clock (superposed: the k-th "
            "file's ped id p becomes k * 10000 + p, as exclude_ids and the logs name them)"
        ),
    )
    file: str | None = Field(None, description="path relative to this scenario file")
    format: Literal["eth_ucy", "obsmat"] = Field(
        "eth_ucy", description="eth_ucy: frame ped x y; obsmat: frame ped x z y vx vz vy"
    )
    seconds_per_step: float = Field(
        None,  # the file's own, filled in by _file_time_base
        validate_default=True,
        gt=0,
        le=10.0,
        description="time between consecutive samples of a person; default: the file's own (biwi_eth*: 2/3, else 0.4)",
    )
    start_s: float = Field(0.0, ge=0, description="dataset time (from the file's first frame) at episode time 0")
    duration_s: float | None = Field(None, gt=0, description="replayed span; default: the scenario's timeout_s")
    offset: Pose2D = Field(default_factory=Pose2D, description="dataset frame -> world frame")
    exclude_ids: tuple[int, ...] = Field((), description="dataset ped ids not replayed")
    tangible: bool = Field(True, description="people push the robot; false: seen by the lidar, no contact forces")
    body: Literal["legged", "capsule"] = Field(
        "legged",
        description=(
            "legged: pelvis, torso, head, arms and legs, walking a gait driven by the replayed speed (the lidar "
            "sees two legs); capsule: one capsule of radius_m (the paper's person; the bench runs it)"
        ),
    )
    radius_m: float = Field(
        PERSON_RADIUS_M,
        gt=0.05,
        le=1.0,
        description=(
            "a capsule person's radius, and the radius every planner is told; a legged body is shaped by "
            "height_m alone (its swung foot reaches 0.35 m ahead at 1.3 m/s)"
        ),
    )
    height_m: float = Field(1.7, gt=0.2, le=2.5)
    tracking_range_m: float = Field(12.0, gt=0, description="people within this distance of the robot are observed")
    history_steps: int = Field(HISTORY_STEPS, ge=1, le=100, description="observed samples per person, the last one now")
    history_dt_s: float = Field(HISTORY_DT_S, gt=0, description="spacing of those samples")

    @field_validator("seconds_per_step", mode="before")
    @classmethod
    def _file_time_base(cls, value: Any, info: ValidationInfo) -> Any:
        # the default time base is the file's own (biwi_eth*: 2/3 s); a 'dataset' that failed its
        # own check is not in info.data, so it is reported once, at its field, not again here
        if value is None:
            source = info.data.get("dataset") or info.data.get("file") or ""
            files = (source,) if isinstance(source, str) else source
            steps = {tracks.seconds_per_step(f) for f in files}
            if len(steps) > 1:
                raise ValueError(
                    f"the superposed datasets {list(files)} have different time bases "
                    f"({', '.join(f'{x:g} s' for x in sorted(steps))} per step); superpose files of one, "
                    "or give seconds_per_step"
                )
            return steps.pop()
        return value

    @field_validator("dataset", mode="before")
    @classmethod
    def _inside_data_dir(cls, value: Any) -> Any:
        # a dataset names a file of the data directory; a path out of it would quietly read
        # whatever it points at, and an absolute one would ignore --data-dir. Checked before the
        # type, so that a wrong type is one error here, not one per member of the union.
        if value is None:
            return value
        many = isinstance(value, (list, tuple))
        if not (isinstance(value, str) or (many and all(isinstance(v, str) for v in value))):
            raise ValueError(f"{value!r} is not a path relative to the data directory, nor a list of such paths")
        if many and not value:
            raise ValueError("an empty list: give one path, or the list of recordings to superpose")
        for one in value if many else (value,):
            if not one or Path(one).is_absolute() or one.startswith("~"):
                raise ValueError(
                    f"{one!r} must be a path relative to the data directory (e.g. "
                    "univ/test/students003.txt); for a file of your own use 'file' (relative to the scenario)"
                )
            if ".." in Path(one).parts:
                raise ValueError(f"{one!r}: '..' is not allowed in a dataset path (it could leave the data directory)")
        return value

    @model_validator(mode="after")
    def _one_source(self) -> People:
        if (self.dataset is None) == (self.file is None):
            raise ValueError(
                "give exactly one of 'dataset' (under the data directory) or 'file' (next to the scenario)"
            )
        return self


class Box(_Model):
    type: Literal["box"]
    center: Point
    size: tuple[Annotated[float, Field(gt=0)], Annotated[float, Field(gt=0)]] = Field(
        description="full lengths along x, y (m)"
    )
    yaw_rad: Finite = 0.0
    height_m: float = Field(1.0, gt=0)
    drawn: bool = Field(
        True,
        description="false: the physics and the lidar see the box and videos do not (a mesh's footprint, "
        "drawn as the mesh: `visuals`)",
    )


class Cylinder(_Model):
    type: Literal["cylinder"]
    center: Point
    radius_m: float = Field(gt=0)
    height_m: float = Field(1.0, gt=0)


class Wall(_Model):
    """A polyline of wall segments (each a thin box)."""

    type: Literal["wall"]
    points: tuple[Point, ...] = Field(min_length=2)
    thickness_m: float = Field(0.1, gt=0)
    height_m: float = Field(1.0, gt=0)

    @model_validator(mode="after")
    def _segments(self) -> Wall:
        for i, (a, b) in enumerate(zip(self.points, self.points[1:])):
            if math.dist(a, b) < 1e-6:
                raise ValueError(f"points {i} and {i + 1} coincide; a wall segment needs two distinct ends")
        return self


class MapFile(_Model):
    """An occupancy map in the ROS map_server format (`twin.rosmap`): its occupied cells become boxes
    when the episode is built (`twin.scenes.resolve`)."""

    type: Literal["map"]
    file: str = Field(description="the map's YAML (image, resolution, origin, ...), relative to this scenario file")
    height_m: float = Field(1.0, gt=0)


class MeshFile(_Model):
    """A mesh (STL, OBJ, PLY, ... through trimesh): its footprint becomes boxes when the episode is
    built (`twin.meshes`, through `twin.scenes.resolve`)."""

    type: Literal["mesh"]
    file: str = Field(description="the mesh file, relative to this scenario file; its units are metres times scale")
    scale: float = Field(1.0, gt=0, le=1000.0, description="the vertices are multiplied by this")
    pose: Pose2D = Field(default_factory=Pose2D, description="the mesh frame in the world: yawed, then moved")
    slice_heights_m: tuple[float, ...] = Field(
        (0.1, 0.5, 1.0),
        min_length=1,
        max_length=20,
        description="heights above the mesh's lowest point where it is cut; the sections' union is its footprint",
    )
    cell_m: float = Field(0.05, ge=0.01, le=1.0, description="the footprint's grid")

    @field_validator("slice_heights_m")
    @classmethod
    def _heights(cls, value: tuple[float, ...]) -> tuple[float, ...]:
        if any(not math.isfinite(h) or h < 0 for h in value):
            raise ValueError(f"slice heights must be finite and >= 0 m, got {list(value)}")
        return value


class VisualMesh(_Model):
    """A mesh that videos draw and nothing else sees: no contacts, no rays, no map. A `{type: mesh}`
    obstacle becomes its footprint's boxes (`drawn: false`) and one of these."""

    file: str = Field(description="the mesh file (STL, OBJ, PLY, ... through trimesh), relative to this scenario file")
    scale: float = Field(1.0, gt=0, le=1000.0, description="the vertices are multiplied by this")
    pose: Pose2D = Field(default_factory=Pose2D, description="the mesh frame in the world: yawed, then moved")


Obstacle = Annotated[Box | Cylinder | Wall | MapFile | MeshFile, Field(discriminator="type")]
_OBSTACLE_TAGS = ("box", "cylinder", "wall", "map", "mesh")


class Lidar(_Model):
    """Slamtec RPLIDAR A2M8 defaults: 800 beams at 10 Hz (8000 samples/s), 0.15-12 m, sigma 0.01 m."""

    beams: int = Field(800, ge=1, le=20000)
    rate_hz: float = Field(10.0, gt=0, le=100.0)
    range_min_m: float = Field(0.15, ge=0)
    range_max_m: float = Field(12.0, gt=0, le=100.0)
    noise_sigma_m: float = Field(0.01, ge=0, le=1.0, description="Gaussian range noise, seeded per episode")

    @model_validator(mode="after")
    def _ranges(self) -> Lidar:
        if self.range_min_m >= self.range_max_m:
            raise ValueError(f"range_min_m {self.range_min_m} must be below range_max_m {self.range_max_m}")
        return self


class PlannerSpec(_Model):
    name: str = Field("dwa", description="a registered planner (twin planners lists them)")
    params: dict[str, Any] = Field(default_factory=dict, description="the planner's own parameters")


class Outputs(_Model):
    dir: str | None = Field(
        None,
        description="output folder, relative to this scenario file (like people.file); "
        "default renders/<scenario name> in the repository; --out overrides",
    )


class Scenario(_Model):
    """One episode: a robot, a goal, people, obstacles, a lidar and a planner."""

    version: Literal[1] = Field(description="schema version of this file")
    name: str = Field(
        max_length=NAME_MAX,
        description="used as a folder name (renders/<name>): letters, digits, "
        "'_', '-' and '.', not starting with '.' or '-'",
    )
    description: str = ""
    seed: int = Field(0, ge=0, lt=2**63, description="one seed per episode: lidar noise and planner generators")
    timeout_s: float = Field(
        gt=0,
        le=3600.0,
        description="episode ends (timeout) at this simulation time; "
        "a whole number of control periods (physics.control_period_s)",
    )
    physics: Physics = Field(default_factory=Physics)
    robot: Robot = Field(default_factory=Robot)
    goal: Goal
    people: People | None = None
    obstacles: tuple[Obstacle, ...] = ()
    scene: Literal["eth", "hotel", "zara1", "zara2"] | None = Field(
        None,
        description=(
            "an ETH/UCY recording's static obstacles (walls, the tram stop, shop fronts, the parked car), "
            "rebuilt from the data directory's originals/ in that recording's benchmark frame and moved by "
            "people.offset like its people (twin/scenes.py); they join obstacles for the physics, lidar, "
            "static map and video"
        ),
    )
    visuals: tuple[VisualMesh, ...] = Field(
        (), description="meshes drawn in videos only (their files made absolute when the episode is built)"
    )
    lidar: Lidar = Field(default_factory=Lidar)
    planner: PlannerSpec = Field(default_factory=PlannerSpec)
    outputs: Outputs = Field(default_factory=Outputs)

    @field_validator("name")
    @classmethod
    def _folder_name(cls, value: str) -> str:
        # one path component: '..' or '.' would write into the parent of renders/ or renders/ itself
        if not _NAME.match(value):
            raise ValueError(
                f"{value!r} must be a single folder name: letters, digits, '_', '-' and '.', "
                "not starting with '.' or '-'"
            )
        return value

    @property
    def lidar_every(self) -> int:
        """Control steps per lidar scan."""
        return int(round((1.0 / self.lidar.rate_hz) / self.physics.control_period_s))

    @property
    def history_dt_s(self) -> float:
        """The spacing of the people history in every observation; the default without people too,
        so that the history's shape does not depend on whether anyone could be tracked."""
        return self.people.history_dt_s if self.people is not None else HISTORY_DT_S

    @property
    def people_duration_s(self) -> float:
        assert self.people is not None
        return self.people.duration_s if self.people.duration_s is not None else self.timeout_s

    def canonical_json(self) -> str:
        """The resolved scenario (defaults filled in) as canonical JSON, what logs hold."""
        return json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))

    def sha256(self) -> str:
        """The scenario's identity: the hash of its canonical JSON without the fields that came later
        where they hold the value every scenario had before them, so a scenario that means what it
        meant then keeps its hash (the regression goldens hold them): a start at rest, no `scene`,
        capsule people, no `visuals`, drawn boxes."""
        doc = self.model_dump(mode="json")
        if not doc["visuals"]:
            del doc["visuals"]
        for o in doc["obstacles"]:
            if o["type"] == "box" and o["drawn"]:
                del o["drawn"]
        start = doc["robot"]["start"]
        if start["v_mps"] == 0 and start["w_radps"] == 0:
            del start["v_mps"], start["w_radps"]
        if doc["scene"] is None:
            del doc["scene"]
        if doc["people"] is not None and doc["people"]["body"] == "capsule":
            del doc["people"]["body"]
        return hashlib.sha256(json.dumps(doc, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def load(path: Path | str, overrides: dict[str, tuple[tuple[str, ...], Any]] | None = None) -> tuple[Scenario, Path]:
    """Load and validate a scenario file; returns it with its resolved path.

    `overrides` maps a command-line flag to the field it sets and its value (`{"--seed": (("seed",), 5)}`);
    they are applied to the file's values before validation, so they meet the same schema, and an
    error in one names the flag. Raises ScenarioError listing every problem as
    `file:line:column: field: message`.
    """
    path = Path(path).resolve()
    try:
        doc = yamlsrc.load(path)
    except yamlsrc.YamlError as e:
        raise ScenarioError([str(e)]) from None
    return validate(doc, overrides), path


def validate(doc: yamlsrc.Located, overrides: dict[str, tuple[tuple[str, ...], Any]] | None = None) -> Scenario:
    """Validate a converted YAML document (with command-line overrides applied) against the schema."""
    if not isinstance(doc.value, dict):
        raise ScenarioError(
            [f"{doc.path}:1:1: the file must be a mapping of scenario fields (version, name, goal, ...)"]
        )
    value = doc.value
    for loc, item in (overrides or {}).values():
        value = _set(value, loc, item)
    try:
        sc = Scenario.model_validate(value)
    except ValidationError as e:
        raise ScenarioError([_describe(doc, err, overrides) for err in e.errors()]) from None
    problems = [_where(doc, loc, overrides) + f"{'.'.join(loc)}: {message}" for loc, message in _consistency(sc)]
    if problems:
        raise ScenarioError(problems)
    return sc


def _set(value: dict[str, Any], loc: tuple[str, ...], item: Any) -> dict[str, Any]:
    """A copy of the mapping `value` with `loc` set to `item` (missing mappings on the way created)."""
    inner = value.get(loc[0]) if len(loc) > 1 else None
    return {**value, loc[0]: _set(inner if isinstance(inner, dict) else {}, loc[1:], item) if len(loc) > 1 else item}


def _where(doc: yamlsrc.Located, loc: tuple[Any, ...], overrides: dict | None, key: bool = False) -> str:
    """`file:line:column: ` of `loc`, or `--flag: ` when a command-line override set it."""
    for flag, (over, _) in (overrides or {}).items():
        if tuple(loc[: len(over)]) == over:
            return f"{flag}: "
    line, col = doc.where(loc, key=key)
    return f"{doc.path}:{line}:{col}: "


def _consistency(sc: Scenario) -> list[tuple[tuple[str, ...], str]]:
    """Problems between fields that each are valid: (field, message) pairs."""
    problems = []
    period = sc.physics.control_period_s
    n = sc.timeout_s / period
    if abs(n - round(n)) > 1e-9 * max(n, 1.0):
        choices = [k * period for k in (math.floor(n), math.ceil(n)) if k >= 1]
        problems.append(
            (
                ("timeout_s",),
                f"{sc.timeout_s:g} s is not a whole number of control periods "
                f"(physics.control_period_s = {period:g} s); use {' or '.join(f'{c:g}' for c in choices)}",
            )
        )
    lidar_ratio = (1.0 / sc.lidar.rate_hz) / period
    if abs(lidar_ratio - round(lidar_ratio)) > 1e-9 * lidar_ratio or round(lidar_ratio) < 1:
        problems.append(
            (
                ("lidar", "rate_hz"),
                f"the lidar period 1/rate_hz = {1 / sc.lidar.rate_hz:g} s must be a whole number of control periods "
                f"(physics.control_period_s = {period:g} s)",
            )
        )
    start, goal, limits = sc.robot.start, sc.goal, sc.robot.limits
    if not limits.v_min_mps <= start.v_mps <= limits.v_max_mps:
        problems.append(
            (
                ("robot", "start", "v_mps"),
                f"{start.v_mps:g} m/s is outside robot.limits [{limits.v_min_mps:g}, {limits.v_max_mps:g}] m/s",
            )
        )
    if abs(start.w_radps) > limits.w_max_radps:
        problems.append(
            (
                ("robot", "start", "w_radps"),
                f"{start.w_radps:g} rad/s is outside robot.limits "
                f"[-{limits.w_max_radps:g}, {limits.w_max_radps:g}] rad/s",
            )
        )
    gap = math.hypot(goal.x - start.x, goal.y - start.y)
    if gap <= goal.tolerance_m:
        problems.append(
            (
                ("goal",),
                f"({goal.x:g}, {goal.y:g}) is {gap:.3g} m from robot.start, within tolerance_m "
                f"({goal.tolerance_m:g} m): the episode would end at t = 0 as a success; move the goal",
            )
        )
    problems.extend((("goal",), message) for message in goal_problems(sc, sc.obstacles, "obstacles"))
    return problems


def goal_problems(sc: Scenario, obstacles: tuple[Obstacle, ...], source: str) -> list[str]:
    """What keeps the robot from the goal among `obstacles` (those of `source`: "obstacles", or a
    scene's): the base centre stays at least the chassis radius from an obstacle, so a goal that deep
    in (or that close outside) one is out of reach once no point within the tolerance is clear."""
    goal, clear, problems = sc.goal, chassis_radius_m(), []
    for i, o in enumerate(obstacles):
        if isinstance(o, MapFile | MeshFile):  # checked as boxes once the file is read (twin.scenes)
            continue
        depth = _depth(o, goal.x, goal.y)
        if depth + clear > goal.tolerance_m:
            where = f"{depth:.3g} m inside its edge" if depth >= 0 else f"{-depth:.3g} m from its edge"
            problems.append(
                f"({goal.x:g}, {goal.y:g}) is {where} ({source}.{i}, a {o.type}); the robot's centre stays "
                f"{clear:g} m (its chassis radius) from obstacles, so it cannot come within tolerance_m "
                f"({goal.tolerance_m:g} m) of the goal; move the goal or the obstacle"
            )
    return problems


def names_files(sc: Scenario) -> bool:
    """True where `sc` still names obstacles in files (`scene`, `{type: map}`, `{type: mesh}`) or a
    visual mesh by a relative path, for `twin.scenes.resolve`."""
    return (
        sc.scene is not None
        or any(isinstance(o, MapFile | MeshFile) for o in sc.obstacles)
        or any(not Path(v.file).is_absolute() for v in sc.visuals)
    )


def require_resolved(sc: Scenario, what: str) -> None:
    """ValueError where `sc` still names obstacles in files: `what` is built only from a scenario that
    `twin.scenes.resolve` has turned into plain obstacles."""
    if names_files(sc):
        raise ValueError(f"{what} needs the scene and maps resolved first (twin.scenes.resolve)")


@functools.cache
def chassis_radius_m() -> float:
    """The radius of the robot's chassis collision cylinder (m), read from the robot file itself (no
    MuJoCo here): the closest the base centre can come to an obstacle."""
    import xml.etree.ElementTree as ET

    for geom in ET.parse(names.ROBOT_XML).iter("geom"):
        if geom.get("name") == names.CHASSIS_GEOM:
            return float(geom.get("size").split()[0])
    raise LookupError(f"{names.ROBOT_XML}: no geom {names.CHASSIS_GEOM!r}")


def _depth(o: Box | Cylinder | Wall, x: float, y: float) -> float:
    """How far (x, y) lies inside the obstacle's footprint (m; negative outside). Walls are a box per segment,
    half a thickness past its ends, as twin.world builds them; for a point in several, the deepest."""
    if isinstance(o, Cylinder):
        return o.radius_m - math.hypot(x - o.center[0], y - o.center[1])
    if isinstance(o, Box):
        boxes = [(o.center, o.size[0] / 2, o.size[1] / 2, o.yaw_rad)]
    else:
        boxes = [
            (
                ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2),
                math.dist(a, b) / 2 + o.thickness_m / 2,
                o.thickness_m / 2,
                math.atan2(b[1] - a[1], b[0] - a[0]),
            )
            for a, b in zip(o.points, o.points[1:])
        ]
    depth = -math.inf
    for centre, hx, hy, yaw in boxes:
        dx, dy = x - centre[0], y - centre[1]
        u, v = math.cos(yaw) * dx + math.sin(yaw) * dy, -math.sin(yaw) * dx + math.cos(yaw) * dy
        depth = max(depth, min(hx - abs(u), hy - abs(v)))
    return depth


def _describe(doc: yamlsrc.Located, err: dict[str, Any], overrides: dict | None = None) -> str:
    # pydantic puts a discriminated union's tag in loc (obstacles.0.box.size); drop it so the
    # path matches the file, and point at the node the error is about.
    loc = tuple(err["loc"])
    file_loc = loc[:2] + loc[3:] if len(loc) >= 3 and loc[0] == "obstacles" and loc[2] in _OBSTACLE_TAGS else loc
    where = _where(doc, file_loc, overrides, key=err["type"] == "extra_forbidden")
    field = ".".join(str(p) for p in file_loc) or "(top level)"
    kind = err["type"]
    if kind == "extra_forbidden":
        message = "unknown field; check the spelling (twin schema lists the fields)"
    elif kind == "missing":
        message = "required field is missing"
    elif kind == "union_tag_invalid" or kind == "union_tag_not_found":
        message = "obstacle 'type' must be one of box, cylinder, wall, map, mesh"
    elif file_loc == ("version",):
        message = (
            f"must be {SCHEMA_VERSION}, written as an integer (the schema version of this file), got {err['input']!r}"
        )
    else:
        message = err["msg"].removeprefix("Value error, ")
        if "input" in err and kind.endswith("_type"):
            message += f" (got {err['input']!r})"
    return f"{where}{field}: {message}"


def locate(path: Path, loc: tuple[Any, ...]) -> str:
    """`file:line:column` of a field in a scenario file, for errors found after validation."""
    loc = tuple(int(p) if isinstance(p, str) and p.isdigit() else p for p in loc)  # list indices
    try:
        line, col = yamlsrc.load(path).where(loc)
    except yamlsrc.YamlError:
        line, col = 0, 0
    return f"{path}:{line}:{col}"


def json_schema() -> dict[str, Any]:
    """The JSON Schema of scenario files (what `twin schema` prints)."""
    return Scenario.model_json_schema()


class FieldError(ValueError):
    """A valid-looking field that failed when used (planner refused its params, memory too small, ...).

    Raised after validation by the component that found it; the CLI adds file:line:column with `locate`.
    """

    def __init__(self, field: tuple[str, ...], message: str) -> None:
        self.field, self.message = field, message
        super().__init__(f"{'.'.join(field)}: {message}")


def memory_fix(memory_mb: int) -> str:
    """What to do when MuJoCo's arena of `memory_mb` MB is too small (raising it stops at the schema's maximum)."""
    if memory_mb < MEMORY_MB_MAX:
        return f"raise physics.memory_mb (now {memory_mb}, at most {MEMORY_MB_MAX}) or replay fewer people"
    return (
        f"physics.memory_mb is at its maximum ({MEMORY_MB_MAX}): replay fewer people (people.exclude_ids, "
        "people.duration_s) or use fewer obstacles"
    )


class DataDirError(ValueError):
    """The dataset directory is missing or does not hold the file a scenario names."""


def people_paths(scenario: Scenario, scenario_path: Path, data_dir: Path | None) -> tuple[Path, ...]:
    """Where the scenario's people files are: under `data_dir` for datasets (several for a superposed
    list), next to the scenario file otherwise."""
    assert scenario.people is not None
    if scenario.people.file is not None:
        p = (scenario_path.parent / scenario.people.file).resolve()
        if not p.is_file():
            what = "is a directory, not a people file" if p.is_dir() else "not found"
            raise DataDirError(f"{scenario_path}: people.file {scenario.people.file!r} {what} (looked for {p})")
        return (p,)
    dataset = scenario.people.dataset
    if data_dir is None:
        raise DataDirError(
            f"{scenario_path}: people.dataset {dataset!r} needs the ETH/UCY data directory; "
            "pass --data-dir DIR or set TWIN_DATA=DIR (the folder holding eth/ hotel/ univ/ zara1/ zara2/)"
        )
    check_data_dir(data_dir)
    paths = []
    for one in (dataset,) if isinstance(dataset, str) else dataset:
        p = (data_dir / one).resolve()
        if not p.is_file():
            what = "is a directory, not a people file," if p.is_dir() else "not found"
            raise DataDirError(f"{scenario_path}: people.dataset {one!r} {what} under {data_dir}")
        paths.append(p)
    return tuple(paths)


def data_dir_of(arg: Path | None) -> Path | None:
    """The ETH/UCY data directory a command was given: `--data-dir`, else `$TWIN_DATA`, else None (resolved)."""
    if arg is not None:
        return Path(arg).resolve()
    env = os.environ.get("TWIN_DATA")
    return Path(env).resolve() if env else None


def check_data_dir(data_dir: Path) -> None:
    """Raise DataDirError unless `data_dir` is an existing directory."""
    if not data_dir.exists():
        raise DataDirError(f"data directory {data_dir} does not exist; pass --data-dir DIR or set TWIN_DATA=DIR")
    if not data_dir.is_dir():
        raise DataDirError(
            f"data directory {data_dir} is not a directory (a file?); pass --data-dir DIR or set "
            "TWIN_DATA=DIR, the folder holding eth/ hotel/ univ/ zara1/ zara2/"
        )


def output_dir(scenario: Scenario, scenario_path: Path, repo: Path) -> Path:
    """The output folder: outputs.dir relative to the scenario file (as people.file is), else renders/<name>."""
    if scenario.outputs.dir is not None:
        return scenario_path.parent / Path(scenario.outputs.dir).expanduser()
    return repo / "renders" / scenario.name
