"""ROS 2 message definitions for the MCAP log, and their `ros2msg` full texts as rosbag2 writes them.

The twin has no ROS installation to read `.msg` files from, so the definitions it logs live here:
the fields and constants of the ROS 2 Humble/Jazzy `common_interfaces` and `rcl_interfaces` files
(comments dropped; field order, types and defaults are what decide the CDR bytes). Each text
references other types exactly as the original file does (`Point position` inside geometry_msgs,
`std_msgs/Header header` across packages), because that spelling decides the `MSG:` lines.

`full_text` concatenates a type with all its dependencies the way rosbag2's
`LocalMessageDefinitionSource::get_full_text` does: the type's own text first, then, depth-first in
sorted order and each type once, a line of 80 `=`, a line `MSG: pkg/Type`, and that type's text.
Tools that decode without ROS (Foxglove, mcap_ros2, rosbags) need this complete text; ROS 2 tools
also expect schema names like `sensor_msgs/msg/LaserScan` (`schema_name`).
"""

from __future__ import annotations

import functools
import re

_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string wstring".split()
)
# rosbag2's MSG_FIELD_TYPE_REGEX: the first token of a line, with an optional array suffix
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
DELIMITER = "=" * 80

DEFINITIONS: dict[str, str] = {
    "builtin_interfaces/Time": "int32 sec\nuint32 nanosec\n",
    "builtin_interfaces/Duration": "int32 sec\nuint32 nanosec\n",
    "std_msgs/Header": "builtin_interfaces/Time stamp\nstring frame_id\n",
    "std_msgs/ColorRGBA": "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
    "geometry_msgs/Point": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Vector3": "float64 x\nfloat64 y\nfloat64 z\n",
    "geometry_msgs/Quaternion": "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    "geometry_msgs/Pose": "Point position\nQuaternion orientation\n",
    "geometry_msgs/PoseStamped": "std_msgs/Header header\nPose pose\n",
    "geometry_msgs/PoseWithCovariance": "Pose pose\nfloat64[36] covariance\n",
    "geometry_msgs/Twist": "Vector3 linear\nVector3 angular\n",
    "geometry_msgs/TwistWithCovariance": "Twist twist\nfloat64[36] covariance\n",
    "geometry_msgs/Transform": "Vector3 translation\nQuaternion rotation\n",
    "geometry_msgs/TransformStamped": "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    "tf2_msgs/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
    "nav_msgs/Odometry": (
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n"
        "geometry_msgs/TwistWithCovariance twist\n"
    ),
    "nav_msgs/Path": "std_msgs/Header header\ngeometry_msgs/PoseStamped[] poses\n",
    "nav_msgs/MapMetaData": (
        "builtin_interfaces/Time map_load_time\nfloat32 resolution\nuint32 width\nuint32 height\n"
        "geometry_msgs/Pose origin\n"
    ),
    "nav_msgs/OccupancyGrid": "std_msgs/Header header\nMapMetaData info\nint8[] data\n",
    "sensor_msgs/LaserScan": (
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities\n"
    ),
    "sensor_msgs/CompressedImage": "std_msgs/Header header\nstring format\nuint8[] data\n",
    "visualization_msgs/UVCoordinate": "float64 u\nfloat64 v\n",
    "visualization_msgs/MeshFile": "string filename\nuint8[] data\n",
    "visualization_msgs/Marker": (
        "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\nint32 LINE_LIST=5\n"
        "int32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\nint32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\n"
        "int32 TRIANGLE_LIST=11\nint32 ARROW_STRIP=12\n"
        "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n"
        "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\ngeometry_msgs/Pose pose\n"
        "geometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\nbuiltin_interfaces/Duration lifetime\n"
        "bool frame_locked\ngeometry_msgs/Point[] points\nstd_msgs/ColorRGBA[] colors\nstring texture_resource\n"
        "sensor_msgs/CompressedImage texture\nUVCoordinate[] uv_coordinates\nstring text\nstring mesh_resource\n"
        "MeshFile mesh_file\nbool mesh_use_embedded_materials\n"
    ),
    "visualization_msgs/MarkerArray": "Marker[] markers\n",
    "diagnostic_msgs/KeyValue": "string key\nstring value\n",
    "diagnostic_msgs/DiagnosticStatus": (
        "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\n"
        "byte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n"
    ),
    "diagnostic_msgs/DiagnosticArray": "std_msgs/Header header\nDiagnosticStatus[] status\n",
}

# Marker.type / Marker.action and DiagnosticStatus.level constants (from the definitions above)
MARKER_CYLINDER, MARKER_LINE_STRIP = 3, 4
MARKER_ADD, MARKER_DELETE, MARKER_DELETEALL = 0, 2, 3
DIAGNOSTIC_OK, DIAGNOSTIC_WARN = 0, 1


def _short(type_name: str) -> str:
    """`pkg/msg/Name` or `pkg/Name` -> `pkg/Name` (the key of DEFINITIONS)."""
    parts = type_name.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return f"{parts[0]}/{parts[2]}"
    if len(parts) == 2:
        return type_name
    raise ValueError(f"message type {type_name!r} is not of the form pkg/Name or pkg/msg/Name")


def _dependencies(type_name: str) -> list[str]:
    """Sorted non-primitive field types of one definition, qualified with its package where bare."""
    package = type_name.split("/")[0]
    deps = set()
    for token in _FIELD_TYPE.findall(DEFINITIONS[type_name]):
        if token in _PRIMITIVES:
            continue
        deps.add(token if "/" in token else f"{package}/{token}")
    return sorted(deps)  # rosbag2 keeps them in a std::set


def schema_name(type_name: str) -> str:
    """The name ROS 2 tools expect for a schema: `sensor_msgs/msg/LaserScan`."""
    package, name = _short(type_name).split("/")
    return f"{package}/msg/{name}"


@functools.cache
def full_text(type_name: str) -> str:
    """The complete `ros2msg` definition of a type: its text, then every dependency once, delimited."""
    root = _short(type_name)
    if root not in DEFINITIONS:
        raise KeyError(f"no message definition for {type_name!r}; twin.ros_msgs.DEFINITIONS has {sorted(DEFINITIONS)}")
    seen: set[str] = set()

    def append(name: str) -> str:
        text = DEFINITIONS[name]
        for dep in _dependencies(name):
            if dep not in DEFINITIONS:
                raise KeyError(f"{name} depends on {dep}, which twin.ros_msgs.DEFINITIONS lacks")
            if dep not in seen:
                seen.add(dep)
                text += f"\n{DELIMITER}\nMSG: {dep}\n" + append(dep)
        return text

    return append(root)
