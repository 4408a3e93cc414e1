"""Every MJCF name the twin looks up, in one place.

The robot file `assets/locobot/locobot.xml` defines the unprefixed names; the world attaches it
with PyMJCF, which prefixes them with `ROBOT_PREFIX`. Ids are resolved once per compiled model
(`twin.world.World`), never by string inside the control loop.
"""

from pathlib import Path

ASSETS = Path(__file__).resolve().parent.parent / "assets"
ROBOT_XML = ASSETS / "locobot" / "locobot.xml"
SCENE_XML = ASSETS / "locobot" / "scene.xml"  # the standalone scene; its floor and light are the arena's

ROBOT_MODEL = "locobot"  # the <mujoco model=...> of locobot.xml; PyMJCF prefixes with "locobot/"
ROBOT_PREFIX = ROBOT_MODEL + "/"

BASE_BODY = "base_link"  # carries the free joint in the robot file
FREE_JOINT = "root"
LEFT_WHEEL_JOINT = "left_wheel"
RIGHT_WHEEL_JOINT = "right_wheel"
LEFT_WHEEL_GEOM = "left_wheel"  # the wheel's one collision geom, named for the part
RIGHT_WHEEL_GEOM = "right_wheel"
LEFT_WHEEL_ACTUATOR = "left_wheel_velocity"
RIGHT_WHEEL_ACTUATOR = "right_wheel_velocity"
CHASSIS_GEOM = "chassis"  # the base's collision cylinder: the robot's inscribed radius
LIDAR_SITE = "lidar"
HOME_KEYFRAME = "home"

# Geom groups: the lidar sees groups 0 and 1 only, so it never sees the robot (group 3),
# anything visual-only (group 2), people's parts above its plane (also group 2) or parked people
# (group 5); renderers show 0-2 by default.
GROUP_WORLD = 0  # floor, obstacles, walls
GROUP_PEOPLE = 1  # people's collision capsules (seen by the lidar even when intangible)
GROUP_VISUAL = 2  # visual-only geometry (Menagerie's "visual" class)
# people's parts that stay above the lidar's plane (twin.world.SCAN_MARGIN_M): they collide (their
# contype says so) and cameras show them, but rays skip them, as they skip visual-only geometry
GROUP_UNSCANNED = GROUP_VISUAL
GROUP_ROBOT_COLLISION = 3  # robot collision geometry (Menagerie's "collision" class)
GROUP_OVERLAY = 4  # goal, plans, trails drawn into the scene for videos
GROUP_PARKED = 5  # people's geoms while they are off stage: the lidar's rays skip them without a test


def person_body(index: int) -> str:
    return f"person_{index}"


def person_geom(index: int, part: str = "capsule") -> str:
    """One of person `index`'s collision geoms, by its `twin.body.Part` name."""
    return f"person_{index}_{part}"


def obstacle_geom(index: int) -> str:
    return f"obstacle_{index}"
