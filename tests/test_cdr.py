"""The compiled CDR encoder against mcap_ros2's, byte for byte, and its input conveniences."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from mcap_ros2._dynamic import serialize_dynamic
from mcap_ros2.decoder import DecoderFactory

from twin import cdr, ros_msgs


def _theirs(type_name: str):
    name = ros_msgs.schema_name(type_name)
    return serialize_dynamic(name, ros_msgs.full_text(type_name))[name]


def _decode(type_name: str, data: bytes):
    from mcap.records import Schema

    name = ros_msgs.schema_name(type_name)
    schema = Schema(id=1, name=name, encoding="ros2msg", data=ros_msgs.full_text(type_name).encode())
    return DecoderFactory().decoder_for("cdr", schema)(data)


HEADER = {"stamp": {"sec": 12, "nanosec": 300_000_000}, "frame_id": "world"}

# one message of each logged type, with what makes CDR tricky: strings of odd lengths before
# float64s, empty and fixed-size arrays, defaults (a Quaternion's w is 1), byte and bool fields
CASES = {
    "geometry_msgs/PoseStamped": {"header": HEADER, "pose": {"position": {"x": 1.5, "y": -2.0}}},
    "tf2_msgs/TFMessage": {
        "transforms": [
            {
                "header": HEADER,
                "child_frame_id": "base_link",
                "transform": {"translation": {"x": 1.0, "y": 2.0, "z": 0.1}, "rotation": {"z": 0.5, "w": 0.8}},
            },
            {"header": {"stamp": {"sec": 1, "nanosec": 2}, "frame_id": "bl"}, "child_frame_id": "laser"},
        ]
    },
    "nav_msgs/Odometry": {
        "header": HEADER,
        "child_frame_id": "base_link",
        "pose": {"pose": {"position": {"x": 3.0}}, "covariance": [0.1] * 36},
        "twist": {"twist": {"linear": {"x": 0.7}, "angular": {"z": -0.2}}},
    },
    "nav_msgs/Path": {
        "header": HEADER,
        "poses": [{"header": HEADER, "pose": {"position": {"x": float(i), "y": 0.5 * i}}} for i in range(5)],
    },
    "sensor_msgs/LaserScan": {
        "header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "laser"},
        "angle_min": -math.pi,
        "angle_max": math.pi,
        "angle_increment": 0.01,
        "range_min": 0.15,
        "range_max": 12.0,
        "ranges": [1.0, float("inf"), -float("inf"), 0.333, 11.9],
    },
    "geometry_msgs/Twist": {"linear": {"x": 0.25}, "angular": {"z": 1.0}},
    "visualization_msgs/MarkerArray": {
        "markers": [
            {"header": HEADER, "ns": "people", "id": 7, "action": 3},
            {
                "header": HEADER,
                "ns": "samples",
                "id": 2,
                "type": 4,
                "pose": {"orientation": {"w": 1.0}},
                "scale": {"x": 0.02},
                "color": {"r": 0.1, "g": 0.2, "b": 0.3, "a": 0.9},
                "frame_locked": True,
                "points": [{"x": 0.1 * i, "y": -0.2 * i, "z": 0.0} for i in range(7)],
                "colors": [{"r": 1.0, "a": 1.0}],
                "text": "héllo",
                "texture": {"header": HEADER, "format": "png", "data": b"\x01\x02\x03"},
                "uv_coordinates": [{"u": 0.5, "v": 0.25}],
                "mesh_file": {"filename": "m.obj", "data": [1, 2, 3, 4, 5]},
                "mesh_use_embedded_materials": True,
            },
        ]
    },
    "diagnostic_msgs/DiagnosticArray": {
        "header": HEADER,
        "status": [
            {"level": 1, "name": "twin/metrics", "message": "running", "hardware_id": "x", "values": []},
            {"level": 0, "name": "p", "values": [{"key": "t_s", "value": "0.1"}, {"key": "k", "value": "null"}]},
        ],
    },
    "sensor_msgs/CompressedImage": {"header": HEADER, "format": "jpeg", "data": list(range(11))},
}


@pytest.mark.parametrize("type_name", sorted(CASES))
def test_bytes_equal_mcap_ros2s(type_name: str) -> None:
    message = CASES[type_name]
    ours = cdr.encoder(type_name)(message)
    assert ours == _theirs(type_name)(message)
    assert ours[:4] == b"\x00\x01\x00\x00"


def test_an_empty_message_is_all_defaults() -> None:
    # every field missing: zeros, empty strings and sequences, and the Quaternion's default w = 1
    for type_name in CASES:
        assert cdr.encoder(type_name)({}) == _theirs(type_name)({}), type_name
    decoded = _decode("geometry_msgs/PoseStamped", cdr.encoder("geometry_msgs/PoseStamped")({}))
    assert decoded.pose.orientation.w == 1.0 and decoded.header.frame_id == ""


def test_layout_worked_by_hand() -> None:
    # Twist: 6 float64 from offset 0 (after the header): 48 bytes, no padding
    twist = cdr.encoder("geometry_msgs/Twist")({"linear": {"x": 1.0}})
    assert len(twist) == 4 + 48 and twist[4:12] == np.float64(1.0).tobytes()
    # PoseStamped: sec (4) nanosec (4) at 0..8; frame_id "world": length 6 (with the NUL) at 8, 6 bytes
    # at 12..18; padding to 24 for the first float64; 7 float64 to 80
    data = cdr.encoder("geometry_msgs/PoseStamped")({"header": HEADER})
    body = data[4:]
    assert body[8:12] == (6).to_bytes(4, "little") and body[12:18] == b"world\0"
    assert body[18:24] == b"\0" * 6 and len(body) == 24 + 7 * 8
    assert body[24 + 6 * 8 :] == np.float64(1.0).tobytes()  # the default w


def test_numpy_arrays_give_the_same_bytes_as_lists() -> None:
    rng = np.random.default_rng(3)
    pts = rng.normal(size=(9, 3))
    listed = {"markers": [{"header": HEADER, "ns": "a", "points": [dict(zip("xyz", p)) for p in pts.tolist()]}]}
    arrays = {"markers": [{"header": HEADER, "ns": "a", "points": pts}]}
    enc = cdr.encoder("visualization_msgs/MarkerArray")
    assert enc(arrays) == enc(listed) == _theirs("visualization_msgs/MarkerArray")(listed)
    colors = rng.uniform(size=(4, 4)).astype(np.float32)
    listed = {"markers": [{"colors": [dict(zip("rgba", c)) for c in colors.tolist()]}]}
    assert enc({"markers": [{"colors": colors}]}) == _theirs("visualization_msgs/MarkerArray")(listed)
    ranges = rng.uniform(0.1, 12.0, 800).astype(np.float32)
    scan = {"header": HEADER, "ranges": ranges}
    assert cdr.encoder("sensor_msgs/LaserScan")(scan) == _theirs("sensor_msgs/LaserScan")(
        {"header": HEADER, "ranges": ranges.tolist()}
    )
    # an empty (0, 3) array is an empty sequence: a count of 0 and no alignment padding
    assert enc({"markers": [{"ns": "abc", "points": np.zeros((0, 3))}]}) == _theirs("visualization_msgs/MarkerArray")(
        {"markers": [{"ns": "abc", "points": []}]}
    )


def test_decoded_back_equal() -> None:
    message = CASES["visualization_msgs/MarkerArray"]
    decoded = _decode("visualization_msgs/MarkerArray", cdr.encoder("visualization_msgs/MarkerArray")(message))
    strip = decoded.markers[1]
    assert strip.text == "héllo" and strip.frame_locked and strip.mesh_use_embedded_materials
    assert [(p.x, p.y) for p in strip.points] == [(0.1 * i, -0.2 * i) for i in range(7)]
    assert bytes(strip.texture.data) == b"\x01\x02\x03" and list(strip.mesh_file.data) == [1, 2, 3, 4, 5]


def test_every_definition_compiles_and_unknown_types_are_refused() -> None:
    for type_name in ros_msgs.DEFINITIONS:
        assert cdr.encoder(type_name)({})[:4] == cdr.HEADER
    assert cdr.encoder("sensor_msgs/msg/LaserScan") is not None
    with pytest.raises(KeyError, match="no message definition"):
        cdr.encoder("sensor_msgs/PointCloud2")


def test_none_and_loose_values_convert_as_mcap_ros2_converts_them() -> None:
    cases = {
        "std_msgs/Header": {"stamp": {"sec": None, "nanosec": 5.0}, "frame_id": None},
        "geometry_msgs/Quaternion": {"x": None, "w": None},  # w's default is 1
        "visualization_msgs/Marker": {"id": np.int64(4), "type": 3.0, "text": None, "frame_locked": 1},
        "sensor_msgs/LaserScan": {"ranges": [1.0, None, 2.5]},
        "diagnostic_msgs/DiagnosticStatus": {"level": 1.0, "values": [{"key": None, "value": "v"}]},
    }
    for type_name, message in cases.items():
        assert cdr.encoder(type_name)(message) == _theirs(type_name)(message), type_name


def test_values_a_type_cannot_hold_are_refused() -> None:
    with pytest.raises(OverflowError, match="float32"):
        cdr.encoder("sensor_msgs/LaserScan")({"ranges": [1e39]})
    with pytest.raises(OverflowError, match="uint8"):
        cdr.encoder("sensor_msgs/CompressedImage")({"data": np.array([1, 300])})
    with pytest.raises(ValueError, match="bytes given for a float32"):
        cdr.encoder("sensor_msgs/LaserScan")({"ranges": b"\x00\x00\x80\x3f"})
    with pytest.raises(ValueError, match=r"shape \(N, 3\)"):  # xy rows are not points
        cdr.encoder("visualization_msgs/MarkerArray")({"markers": [{"points": np.zeros((3, 2))}]})
    # infinities themselves are values a float32 holds (a scan's no-return)
    assert cdr.encoder("sensor_msgs/LaserScan")({"ranges": [math.inf]}) == _theirs("sensor_msgs/LaserScan")(
        {"ranges": [math.inf]}
    )


def test_an_array_of_float64_messages_after_a_bool_is_padded_as_a_list_would_be() -> None:
    # uv_coordinates (float64 pairs) follow texture's uint8 data: the array must pad to 8 itself
    uv = np.array([[0.5, 0.25], [1.0, 0.75]])
    for data in ([1], [1, 2, 3], []):
        listed = {"texture": {"data": data}, "uv_coordinates": [{"u": u, "v": v} for u, v in uv.tolist()]}
        arrays = {"texture": {"data": data}, "uv_coordinates": uv}
        enc = cdr.encoder("visualization_msgs/Marker")
        assert enc(arrays) == enc(listed) == _theirs("visualization_msgs/Marker")(listed), data


def test_integer_arrays_convert_exactly_and_nan_is_refused() -> None:
    # numpy would make a float64 array of a mix (or of uint64 values beyond int64) and round or wrap it
    assert cdr._numbers([2**64 - 1, 1], "uint64").tolist() == [2**64 - 1, 1]
    assert cdr._numbers([2**63 - 1, 0.0], "int64").tolist() == [2**63 - 1, 0]
    assert cdr._numbers([2**62 + 1, 0.5], "int64").tolist() == [2**62 + 1, 0]
    assert cdr._numbers(np.array([1.9, -1.9]), "int32").tolist() == [1, -1]  # int() truncates
    with pytest.raises(ValueError, match="NaN"):
        cdr.encoder("sensor_msgs/CompressedImage")({"data": [1.0, math.nan]})
    with pytest.raises(OverflowError, match="uint64"):
        cdr._numbers([2**64], "uint64")


def test_float_rows_beyond_float32_and_bools_from_any_array() -> None:
    with pytest.raises(OverflowError, match="ColorRGBA"):
        cdr.encoder("visualization_msgs/Marker")({"colors": np.array([[1e39, 0.0, 0.0, 1.0]])})
    # a bool field given a uint8 array holds truth values, 0 or 1, as mcap_ros2 writes bool(value)
    assert cdr._numbers(np.array([0, 2, 1], dtype=np.uint8), "bool").tolist() == [0, 1, 1]
    assert cdr._numbers([None, 3, 0], "bool").tolist() == [0, 1, 0]


def test_defaults_are_read_as_rosidl_reads_them() -> None:
    assert cdr._default("bool", "1") is True and cdr._default("bool", "True") is True
    assert cdr._default("bool", "0") is False
    assert cdr._default("string", '"q"') == "q" and cdr._default("string", "'q'") == "q"
    assert cdr._default("string", "\"'q'\"") == "'q'"  # one pair of quotes, as mcap_ros2
    assert cdr._default("float64", "1") == 1.0 and cdr._default("int32", "0x10") == 16


# ---------------------------------------------------------------------------------------------
# Rows: many messages of one template, some primitive leaves varying
# ---------------------------------------------------------------------------------------------

PERSON = {
    "header": {"frame_id": "world"},
    "ns": "people",
    "type": 3,
    "pose": {"position": {"z": 0.85}, "orientation": {"x": 0.0}},
    "scale": {"x": 0.6, "y": 0.6, "z": 1.7},
}
PERSON_PATHS = [
    "header.stamp.sec",
    "header.stamp.nanosec",
    "id",
    "pose.position.x",
    "pose.position.y",
    "pose.orientation.z",
    "pose.orientation.w",
    "color.r",
    "color.a",
    "frame_locked",
]


def _person_columns(n: int, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    return [
        np.full(n, 12),
        rng.integers(0, 10**9, n),
        rng.integers(-(2**31), 2**31, n),
        rng.normal(size=n) * 10,
        rng.normal(size=n).tolist(),  # a list converts as an array does
        rng.normal(size=n),
        rng.normal(size=n),
        rng.uniform(size=n),
        rng.uniform(size=n).astype(np.float32),
        rng.integers(0, 2, n).astype(bool),
    ]


def _as_dicts(template: dict, paths: list[str], columns: list) -> list[dict]:
    """The messages a block stands for, one dict each, as the per-message path takes them."""
    out = []
    for r in range(len(columns[0])):
        m = template
        for path, column in zip(paths, columns):
            value = column[r]
            m = cdr._set(m, path.split("."), value.item() if isinstance(value, np.generic) else value)
        out.append(m)
    return out


def _at(start: int) -> bytearray:
    return bytearray(cdr.HEADER + b"\x07" * start)


def test_rows_layout_worked_by_hand() -> None:
    layout = cdr.RowLayout("visualization_msgs/Marker", PERSON, PERSON_PATHS[:8])
    # from offset 0: sec 0, nanosec 4; frame_id's count at 8, "world\0" 12..18; ns's count at 20 (aligned
    # to 4), "people\0" 24..31; id at 32, type 36, action 40; position x at 48 (aligned to 8: 44 -> 48),
    # y 56, z 64; orientation x 72, y 80, z 88, w 96; scale 104..128; colour r at 128
    base, offsets = layout._phases[0]
    assert offsets == [0, 4, 32, 48, 56, 88, 96, 128]
    # from offset 1 the row's own offsets: sec at stream offset 4 (row 3), nanosec 7; frame_id's count at 11,
    # its 6 bytes 15..21; ns's count at 23, "people\0" 27..34; id 35 (stream 36); position x at stream 48,
    # row 47; orientation z 87, w 95; colour r 127 (stream 128)
    assert layout._phases[1][1] == [3, 7, 35, 47, 55, 87, 95, 127]
    # the whole row from offset 0: colour to 144; lifetime 144..152; frame_locked 152; points' and colors'
    # counts 156..164 (padded from 153); texture_resource "": count 164, NUL 168; texture: stamp 172..180,
    # frame_id "" 180..185, format "" 188..193, data's count 196..200; uv_coordinates' count 200..204;
    # text "" 204..209; mesh_resource "" 212..217; mesh_file: filename "" 220..225, data's count 228..232;
    # mesh_use_embedded_materials 232: 233 bytes
    assert len(base) == 233 == len(cdr.encoder("visualization_msgs/Marker")(PERSON)) - 4


@pytest.mark.parametrize("n", [0, 1, 2, 37])
def test_rows_give_the_per_message_bytes_from_every_starting_offset(n: int) -> None:
    layout = cdr.RowLayout("visualization_msgs/Marker", PERSON, PERSON_PATHS)
    columns = _person_columns(n)
    block = layout.rows(columns)
    assert len(block) == n
    encode_into = cdr._encode_into("visualization_msgs/Marker")
    for start in range(8):
        ours, theirs = _at(start), _at(start)
        block.write(ours, "visualization_msgs/Marker")
        for m in _as_dicts(PERSON, PERSON_PATHS, columns):
            encode_into(theirs, m)
        assert ours == theirs, start


def test_rows_among_message_dicts_in_a_sequence() -> None:
    # blocks and dicts mixed, so that blocks start at several offsets; a Path's poses too
    layout = cdr.RowLayout("visualization_msgs/Marker", PERSON, PERSON_PATHS)
    gone = cdr.RowLayout("visualization_msgs/Marker", {"ns": "people", "action": 2}, ["id"])
    a, b = _person_columns(5, seed=1), _person_columns(3, seed=2)
    odd = {"ns": "x", "text": "ab"}
    ours = {"markers": [odd, layout.rows(a), gone.rows([[4, 9]]), odd, layout.rows(b), layout.rows(_person_columns(0))]}
    listed = {
        "markers": [
            odd,
            *_as_dicts(PERSON, PERSON_PATHS, a),
            *_as_dicts({"ns": "people", "action": 2}, ["id"], [[4, 9]]),
            odd,
            *_as_dicts(PERSON, PERSON_PATHS, b),
        ]
    }
    data = cdr.encoder("visualization_msgs/MarkerArray")(ours)
    assert data == _theirs("visualization_msgs/MarkerArray")(listed)
    assert len(_decode("visualization_msgs/MarkerArray", data).markers) == 2 + 5 + 2 + 3
    pose = {"header": {"frame_id": "world"}, "pose": {"orientation": {"x": 0.0}}}
    paths = ["header.stamp.nanosec", "pose.position.x", "pose.orientation.w"]
    columns = [[1, 2, 3], [0.5, -1.0, 2.0], [None, 0.0, 0.5]]  # None: the field's default (w: 1)
    poses = cdr.RowLayout("geometry_msgs/PoseStamped", pose, paths).rows(columns)
    path = {"header": HEADER, "poses": [poses]}
    listed = {"header": HEADER, "poses": _as_dicts(pose, paths, columns)}
    assert cdr.encoder("nav_msgs/Path")(path) == _theirs("nav_msgs/Path")(listed)
    with pytest.raises(ValueError, match="rows of visualization_msgs/Marker given for a sequence of"):
        cdr.encoder("nav_msgs/Path")({"poses": [layout.rows(a)]})


@pytest.mark.parametrize(
    ("path", "what"),
    [
        ("pose", "is a message"),
        ("ns", "is a string"),
        ("header.frame_id", "is a string"),
        ("points", "is an array"),
        ("points.x", "goes through 'points'"),
        ("id.x", "goes through 'id'"),
        ("pose.position.q", "has no field 'q'"),
    ],
)
def test_rows_vary_only_primitive_leaves(path: str, what: str) -> None:
    with pytest.raises(ValueError, match=what):
        cdr.RowLayout("visualization_msgs/Marker", PERSON, [path])


@pytest.mark.parametrize(
    ("path", "value"),
    [
        ("color.r", 1e39),  # beyond float32
        ("color.r", 3.4028235e38),  # beyond float32's largest, but rounds to it: held
        ("color.r", np.finfo(np.float32).max.item()),
        ("color.r", math.inf),  # an infinity is a float32
        ("id", 2**31),
        ("id", 2**31 - 1),
        ("id", -(2**31) - 1),
        ("id", 2.9),  # int() truncates
        ("id", math.nan),
        ("header.stamp.nanosec", -1),
        ("header.stamp.nanosec", 2**32 - 1),
        ("pose.position.x", 10**400),  # no float64
    ],
)
def test_rows_convert_and_refuse_values_as_the_per_message_path(path: str, value) -> None:
    layout = cdr.RowLayout("visualization_msgs/Marker", PERSON, [path])
    message = cdr._set(PERSON, path.split("."), value)
    try:
        expected = cdr.encoder("visualization_msgs/Marker")(message)
    except (OverflowError, ValueError, struct.error):
        with pytest.raises((OverflowError, ValueError), match=path.replace(".", r"\.")):
            layout.rows([[value]])
        with pytest.raises((OverflowError, ValueError)):
            layout.rows([np.array([value])])
        return
    for column in ([value], np.array([value])):
        buf = bytearray(cdr.HEADER)
        layout.rows([column]).write(buf, "visualization_msgs/Marker")
        assert bytes(buf) == expected, column


def test_rows_are_refused_outside_a_sequence() -> None:
    # a block stands for messages only in a T[] field; as one message field it is an error, even when
    # empty (an empty block is no absent message, whose defaults would be written)
    layout = cdr.RowLayout("geometry_msgs/Pose", {}, ["position.x"])
    for block in (layout.rows([[1.0]]), layout.rows([[]])):
        with pytest.raises(TypeError, match=r"only in a sequence \(T\[\]\) field"):
            cdr.encoder("geometry_msgs/PoseStamped")({"pose": block})
