"""World assembly: arena + attached LoCoBot + obstacles + one mocap body per person, compiled once.

Built with dm_control's PyMJCF so the robot file stays a standalone Menagerie-style model and its
names get the `locobot/` prefix on attachment. Everything the control loop needs from the model
(ids, geom sets) is resolved here once; nothing downstream looks names up by string.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import mujoco
import numpy as np
from dm_control import mjcf

from twin import names
from twin.body import SKIN_RGBA, CapsuleFigure, Figure, figure_of, lowest_z
from twin.people import offstage_xy
from twin.scenario import Box, Cylinder, FieldError, Scenario, Wall, memory_fix, require_resolved

ROBOT_XML, SCENE_XML = names.ROBOT_XML, names.SCENE_XML


@dataclass(frozen=True)
class World:
    """A compiled episode world and the ids the loop uses (resolved once)."""

    model: mujoco.MjModel
    data: mujoco.MjData
    xml: str
    robot_root_body: int  # the body carrying the robot's free joint
    base_body: int
    lidar_site: int
    robot_geoms: np.ndarray  # (G_r,) geom ids of the robot
    figure: Figure  # the people's bodies (twin.body) it was built with; a run poses them with a figure of its own
    person_mocap: np.ndarray  # (P,) mocap ids, in PeopleReplay.ids order
    person_geoms: np.ndarray  # (P, G) collision geom ids, in the figure's `parts` order
    obstacle_geoms: np.ndarray  # (G_o,) static obstacle geom ids (floor excluded)
    floor_geom: int
    undrawn_geoms: np.ndarray  # obstacle geoms videos leave out (`Box.drawn`: a mesh's footprint, drawn as the mesh)


def build(scenario: Scenario, people_count: int) -> World:
    """Assemble and compile the world for `scenario` with `people_count` replayed people."""
    if not ROBOT_XML.is_file():
        raise FileNotFoundError(
            f"robot model {ROBOT_XML} not found; install the project from its checkout (pip install -e .)"
        )
    arena = mjcf.RootElement(model="world")
    robot = mjcf.from_path(str(ROBOT_XML))
    # The robot file is standalone (its own options and free joint, Menagerie style). PyMJCF
    # refuses a free joint below the attachment frame, so it moves to the frame.
    base = robot.find("body", names.BASE_BODY)
    if base.freejoint is not None:
        base.freejoint.remove()
    # the home keyframe's base height is where the robot rests on its soft contacts (no drop at start)
    home = robot.find("key", names.HOME_KEYFRAME)
    rest_z = float(home.qpos[2]) if home is not None and home.qpos is not None else 0.0
    if home is not None:
        home.remove()  # its qpos would not match a world with more joints
    _add_floor_and_light(arena)
    frame = arena.attach(robot)
    frame.add("freejoint", name=names.FREE_JOINT)
    # after attach: PyMJCF merges the attached model's <option> into the arena, which would
    # otherwise overwrite the scenario's timestep with the robot file's
    _copy_options(robot, arena)
    arena.option.timestep = scenario.physics.timestep_s
    arena.size.memory = f"{scenario.physics.memory_mb}M"
    start = scenario.robot.start
    frame.pos = [start.x, start.y, rest_z]
    frame.quat = [math.cos(start.yaw_rad / 2), 0.0, 0.0, math.sin(start.yaw_rad / 2)]
    undrawn = _add_obstacles(arena, scenario)
    _add_visuals(arena, scenario)
    # The model's extent sets the renderer's clipping planes; parked people (people.offstage_xy) would
    # make it kilometres, so it is taken from the scene the robot works in.
    center, extent = _scene_bounds(scenario)
    arena.statistic.center = [center[0], center[1], 0.5]
    arena.statistic.extent = extent
    people = scenario.people
    figure = figure_of(scenario)
    # compiled where PeopleBodies parks people who are not visible (they are placed every step)
    for i, park_xy in enumerate(offstage_xy(people_count)):
        _add_person(arena, i, (float(park_xy[0]), float(park_xy[1])), figure, people.tangible)

    xml = arena.to_xml_string()
    try:
        model = mujoco.MjModel.from_xml_string(xml, arena.get_assets())
    except ValueError as e:
        if "memory" not in str(e):
            raise
        raise FieldError(
            ("physics", "memory_mb"),
            f"{scenario.physics.memory_mb} MB is too small for this world "
            f"({people_count} people): {memory_fix(scenario.physics.memory_mb)}. MuJoCo said: "
            f"{str(e).splitlines()[0]}",
        ) from None
    # MuJoCo resets the simulation on NaN/huge values by default (mj_step's checks, unless the
    # `autoreset` flag is disabled: MJCF reference, option/flag); a diverging run must be an
    # error we report, never a silent jump back to the start.
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_AUTORESET)
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)  # the start pose: where the lidar's plane lies

    def body(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)

    def geom(name: str) -> int:
        return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, name)

    base_id = body(names.ROBOT_PREFIX + names.BASE_BODY)
    root_id = int(model.body_rootid[base_id])
    robot_bodies = np.flatnonzero(model.body_rootid == root_id)
    robot_geoms = np.flatnonzero(np.isin(model.geom_bodyid, robot_bodies))
    person_bodies = np.array([body(names.person_body(i)) for i in range(people_count)], dtype=np.int64)
    person_mocap = model.body_mocapid[person_bodies].astype(np.int64) if people_count else np.zeros(0, np.int64)
    person_geoms = np.array(
        [[geom(names.person_geom(i, part.name)) for part in figure.parts] for i in range(people_count)], dtype=np.int64
    ).reshape(people_count, len(figure.parts))
    if figure.limbs and people_count:
        _let_limbs_swing(model, person_bodies, person_geoms, figure)
    lidar_site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, names.ROBOT_PREFIX + names.LIDAR_SITE)
    _unscanned_above(model, person_geoms, figure, float(data.site_xpos[lidar_site][2]))
    _untouchable_above(model, person_geoms, figure, _robot_top_z(model, data, robot_geoms))
    n_obstacle_geoms = _count_obstacle_geoms(scenario)
    obstacle_geoms = np.array([geom(names.obstacle_geom(i)) for i in range(n_obstacle_geoms)], dtype=np.int64)
    floor = geom("floor")
    return World(
        model=model,
        data=data,
        xml=xml,
        robot_root_body=root_id,
        base_body=base_id,
        lidar_site=lidar_site,
        robot_geoms=robot_geoms,
        figure=figure,
        person_mocap=person_mocap,
        person_geoms=person_geoms,
        obstacle_geoms=obstacle_geoms,
        floor_geom=floor,
        undrawn_geoms=obstacle_geoms[undrawn] if len(undrawn) else np.zeros(0, np.int64),
    )


# A person's part whose lowest point stays this far above the lidar's plane is left out of the rays
# (names.GROUP_UNSCANNED): the plane reaches it only 12 m out with the robot pitched 0.5 deg, or 3 m
# out at 1.9 deg. It saves bounding the upper body (torso, head, arms of a 1.7 m person, lowest
# 0.78 m against the 0.637 m plane) for every beam; the legs, which the plane cuts, stay.
SCAN_MARGIN_M = 0.1


def set_constants(world: World) -> None:
    """`mj_setConst` for a world whose start pose (qpos0) changed: it recomputes the model's derived
    constants, among them the geom frame flags and the bounding-volume trees that `_let_limbs_swing`
    set for swinging limbs, so those are set again."""
    model = world.model
    mujoco.mj_setConst(model, world.data)
    if world.figure.limbs and len(world.person_geoms):
        bodies = model.geom_bodyid[world.person_geoms[:, 0]]
        _let_limbs_swing(model, bodies, world.person_geoms, world.figure)


def _let_limbs_swing(model: mujoco.MjModel, bodies: np.ndarray, geoms: np.ndarray, figure: Figure) -> None:
    """Make the compiled model follow limbs that PeopleBodies turns by their geom poses.

    The compiler marks geoms whose frame it can take from the body's (the limbs hang unturned, so
    "same rotation"); the kinematics would then never turn them: limbs get the full transform. And the
    collision midphase tests a body's geoms through a bounding-volume tree compiled around the pose
    they had (straight down), which a swung foot leaves (0.35 m ahead at 1.3 m/s): every node of a
    person's tree becomes a cube around the body's centre of mass that holds any pose of the figure
    (a cylinder of `reach_m` from the floor to the top of the head), whatever its inertial axes."""
    model.geom_sameframe[geoms[:, list(figure.limbs)]] = mujoco.mjtSameFrame.mjSAMEFRAME_NONE
    for body in bodies:
        com = model.body_ipos[body]
        half = float(np.hypot(figure.reach_m + np.hypot(com[0], com[1]), max(com[2], figure.height_m - com[2])))
        adr, num = int(model.body_bvhadr[body]), int(model.body_bvhnum[body])
        model.bvh_aabb[adr : adr + num] = [0.0, 0.0, 0.0, half, half, half]


def _unscanned_above(model: mujoco.MjModel, person_geoms: np.ndarray, figure: Figure, scan_z: float) -> None:
    for k, part in enumerate(figure.parts):
        if lowest_z(part) > scan_z + SCAN_MARGIN_M:
            model.geom_group[person_geoms[:, k]] = names.GROUP_UNSCANNED


# A person's part whose lowest point stays this far above the robot's highest colliding point is left
# out of contacts: it can touch nothing (people do not collide with each other or the static world), and
# PeopleBodies then poses it at control steps only. For a 1.7 m person that is the pelvis, torso, head
# and arms (lowest 0.78 m against the LoCoBot's 0.648 m tower); the legs stay.
TOUCH_MARGIN_M = 0.1


def _robot_top_z(model: mujoco.MjModel, data: mujoco.MjData, robot_geoms: np.ndarray) -> float:
    """The height of the robot's highest colliding point at its start pose (each geom's bounding box)."""
    tops = [
        data.geom_xpos[g][2]
        + data.geom_xmat[g][6:9] @ model.geom_aabb[g][:3]
        + np.abs(data.geom_xmat[g][6:9]) @ model.geom_aabb[g][3:]
        for g in robot_geoms
        if model.geom_contype[g] or model.geom_conaffinity[g]
    ]
    return float(max(tops, default=0.0))


def _untouchable_above(model: mujoco.MjModel, person_geoms: np.ndarray, figure: Figure, robot_top_z: float) -> None:
    for k, part in enumerate(figure.parts):
        if lowest_z(part) > robot_top_z + TOUCH_MARGIN_M:
            model.geom_contype[person_geoms[:, k]] = 0
            model.geom_conaffinity[person_geoms[:, k]] = 0


def _scene_bounds(scenario: Scenario) -> tuple[tuple[float, float], float]:
    pts = [(scenario.robot.start.x, scenario.robot.start.y), (scenario.goal.x, scenario.goal.y)]
    for o in scenario.obstacles:
        pts.extend(o.points if isinstance(o, Wall) else [o.center])
    xy = np.array(pts)
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    return (float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2)), float(max(np.linalg.norm(hi - lo), 4.0))


def _copy_options(robot: mjcf.RootElement, arena: mjcf.RootElement) -> None:
    for key, value in robot.option.get_attributes().items():
        setattr(arena.option, key, value)
    flags = robot.option.flag.get_attributes() if robot.option.flag is not None else {}
    for key, value in flags.items():
        setattr(arena.option.flag, key, value)
    compiler = robot.compiler.get_attributes()
    if "angle" in compiler:
        arena.compiler.angle = compiler["angle"]


def _add_floor_and_light(arena: mjcf.RootElement) -> None:
    """Copy the arena of `scene.xml` (its <visual>, <asset> and <worldbody> elements) into `arena`.

    The robot's own <include> and the standalone viewer's <statistic> are left out: the world has its
    own robot attachment and sets its statistic from the scene.
    """
    root = ElementTree.parse(SCENE_XML).getroot()
    for section in root:
        if section.tag == "visual":
            for child in section:
                element = getattr(arena.visual, child.tag)
                for key, value in child.attrib.items():
                    setattr(element, key, value)
        elif section.tag in ("asset", "worldbody"):
            parent = getattr(arena, section.tag)
            for child in section:
                parent.add(child.tag, **child.attrib)
    floor = arena.worldbody.find("geom", "floor")
    if floor is None or floor.group != names.GROUP_WORLD:
        raise ValueError(f"{SCENE_XML}: needs a geom named 'floor' in group {names.GROUP_WORLD} (the lidar's world)")


def _count_obstacle_geoms(scenario: Scenario) -> int:
    return sum(len(o.points) - 1 if isinstance(o, Wall) else 1 for o in scenario.obstacles)


OBSTACLE_RGBA = (0.55, 0.5, 0.45, 1.0)


def _add_visuals(arena: mjcf.RootElement, scenario: Scenario) -> None:
    """The scenario's visual meshes, drawn (group GROUP_VISUAL: the rays skip it) and touching nothing."""
    if not scenario.visuals:
        return
    from twin import meshes  # trimesh, loaded only for a scenario with meshes

    for k, v in enumerate(scenario.visuals):
        vertices, faces = meshes.load(Path(v.file), v.scale, v.pose.x, v.pose.y, v.pose.yaw_rad)
        # in world coordinates; "shell": an open surface (a lone wall) has an area but no volume
        arena.asset.add("mesh", name=f"visual_mesh_{k}", vertex=vertices.ravel(), face=faces.ravel(), inertia="shell")
        arena.worldbody.add(
            "geom",
            name=f"visual_{k}",
            type="mesh",
            mesh=f"visual_mesh_{k}",
            group=names.GROUP_VISUAL,
            contype=0,
            conaffinity=0,
            rgba=list(OBSTACLE_RGBA),
        )


def _add_obstacles(arena: mjcf.RootElement, scenario: Scenario) -> list[int]:
    """Add the obstacles' geoms; returns the indices (among them) of those videos leave out."""
    require_resolved(scenario, "the world")
    rgba = list(OBSTACLE_RGBA)
    undrawn: list[int] = []
    i = 0
    for o in scenario.obstacles:
        if isinstance(o, Box):
            if not o.drawn:
                undrawn.append(i)
            arena.worldbody.add(
                "geom",
                name=names.obstacle_geom(i),
                type="box",
                group=names.GROUP_WORLD,
                size=[o.size[0] / 2, o.size[1] / 2, o.height_m / 2],
                pos=[o.center[0], o.center[1], o.height_m / 2],
                euler=[0, 0, o.yaw_rad],
                rgba=rgba,
            )
            i += 1
        elif isinstance(o, Cylinder):
            arena.worldbody.add(
                "geom",
                name=names.obstacle_geom(i),
                type="cylinder",
                group=names.GROUP_WORLD,
                size=[o.radius_m, o.height_m / 2],
                pos=[o.center[0], o.center[1], o.height_m / 2],
                rgba=rgba,
            )
            i += 1
        else:
            for a, b in zip(o.points, o.points[1:]):
                length = math.dist(a, b)
                # extend each segment by half a thickness at both ends so polyline corners close
                arena.worldbody.add(
                    "geom",
                    name=names.obstacle_geom(i),
                    type="box",
                    group=names.GROUP_WORLD,
                    size=[length / 2 + o.thickness_m / 2, o.thickness_m / 2, o.height_m / 2],
                    pos=[(a[0] + b[0]) / 2, (a[1] + b[1]) / 2, o.height_m / 2],
                    euler=[0, 0, math.atan2(b[1] - a[1], b[0] - a[0])],
                    rgba=rgba,
                )
                i += 1
    return undrawn


def _add_person(arena: mjcf.RootElement, i: int, park_xy: tuple[float, float], figure: Figure, tangible: bool) -> None:
    # Body origin on the floor below the person's centre; x along the walking direction. The limbs are
    # geoms of this one mocap body, compiled hanging straight down; PeopleBodies swings them.
    contact = 1 if tangible else 0
    person = arena.worldbody.add("body", name=names.person_body(i), mocap=True, pos=[park_xy[0], park_xy[1], 0.0])
    for part in figure.parts:
        shape = {"type": "sphere", "size": [part.radius_m]}
        if part.half_m > 0:
            shape = {"type": "capsule", "size": [part.radius_m, part.half_m]}
            if part.axis == "y":
                shape["zaxis"] = [0, 1, 0]
        person.add(
            "geom",
            name=names.person_geom(i, part.name),
            pos=list(part.center),
            group=names.GROUP_PEOPLE,
            contype=contact,
            conaffinity=contact,
            rgba=[0.25, 0.45, 0.75, 1.0],
            **shape,
        )
    if isinstance(figure, CapsuleFigure):
        # visual only: a head and a nose that shows the heading
        height, radius = figure.height_m, figure.radius_m
        person.add(
            "geom",
            type="sphere",
            size=[0.11],
            pos=[0, 0, height - 0.05],
            group=names.GROUP_VISUAL,
            contype=0,
            conaffinity=0,
            mass=0,
            rgba=list(SKIN_RGBA),
        )
        person.add(
            "geom",
            type="box",
            size=[0.06, 0.04, 0.03],
            pos=[radius, 0, height - 0.35],
            group=names.GROUP_VISUAL,
            contype=0,
            conaffinity=0,
            mass=0,
            rgba=[0.9, 0.9, 0.9, 1.0],
        )
