"""ROS 2 CDR encoding of the log's messages, compiled once per type from `twin.ros_msgs.DEFINITIONS`.

mcap_ros2's encoder walks the parsed definition field by field for every message, and at 10 Hz
with a crowd's markers, a plan and its samples that walk was most of the episode loop's time with
a log on (issue 14). Here each type becomes one generated Python function: the nested messages
that are not arrays are flattened into runs of primitives, each run packed by one `struct.Struct`
chosen by the run's starting alignment, and arrays of primitives are written with one numpy
`tobytes`.

The bytes are exactly mcap_ros2's (tests compare them message by message): little-endian CDR with
its 4-byte encapsulation header `00 01 00 00`; a primitive of n bytes starts at a multiple of
min(n, 8) counted from the end of that header; a string is a uint32 length (with the terminating
NUL), its UTF-8 bytes and a NUL; a sequence is a uint32 count and its elements, whose alignment
padding is written only when there is an element; a fixed-size array has no count and is padded
with defaults or cut to its size; a message with no fields is one uint8 0.

Input: the dicts mcap_ros2 takes, converted as it converts them (a missing or None field is the
definition's default or zero, a missing or None message field an empty message, an integer field
takes int() of its value; a value its type cannot hold is an error, never wrapped or made infinite),
and also
- a primitive array as a numpy array, a list or a tuple;
- a sequence (not a fixed-size array) of a message type whose fields are all of one primitive type
  (geometry_msgs/Point: 3 float64; std_msgs/ColorRGBA: 4 float32) as an (N, F) numpy array, columns
  in field order;
- in a sequence (not a fixed-size array) of messages, `Rows` blocks among the message dicts: a block
  of a `RowLayout` stands for its N messages, in order. A crowd's markers are one template but for a
  few numbers each (id, position, heading, colour), so a `RowLayout` works out the template's bytes and
  where those numbers lie once, and a block of N rows is the template repeated with the numbers written
  in by a few numpy operations, not N calls of the message's function.
"""

from __future__ import annotations

import functools
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from twin import ros_msgs

HEADER = b"\x00\x01\x00\x00"  # CDR_LE encapsulation, no options

# primitive -> (struct code, size in bytes); bool is written as one byte 0/1, char as int8 (mcap_ros2)
_PRIMITIVES: dict[str, tuple[str, int]] = {
    "bool": ("?", 1),
    "byte": ("B", 1),
    "char": ("b", 1),
    "int8": ("b", 1),
    "uint8": ("B", 1),
    "int16": ("h", 2),
    "uint16": ("H", 2),
    "int32": ("i", 4),
    "uint32": ("I", 4),
    "int64": ("q", 8),
    "uint64": ("Q", 8),
    "float32": ("f", 4),
    "float64": ("d", 8),
}
# the same little-endian layouts as numpy dtypes (a bool array is written as its bytes 0/1)
_DTYPES = {name: "<u1" if name == "bool" else "<" + code for name, (code, _) in _PRIMITIVES.items()}
_NUMPY = {name: np.dtype(_DTYPES[name]) for name in _PRIMITIVES if name != "bool"}  # (a bool is converted)
_FIELD = re.compile(
    r"^(?P<type>[A-Za-z0-9_/]+)(?:\[(?P<size>\d*)\])?\s+(?P<name>[A-Za-z0-9_]+)(?:\s+(?P<default>\S.*))?$"
)

Encoder = Callable[[dict[str, Any]], bytes]


@dataclass(frozen=True)
class Field:
    name: str
    type: str  # a primitive, "string", or a message type "pkg/Name"
    array: int | None  # None: not an array; 0: a sequence; n > 0: a fixed-size array of n
    default: Any  # a primitive's default (the definition's, else zero), else None


def _default(type_name: str, text: str | None) -> Any:
    """A field's default from its definition's text, read as rosidl reads it (one pair of quotes
    around a string; `true` or 1 for a bool)."""
    if type_name == "string":
        if text is None:
            return ""
        return text[1:-1] if len(text) >= 2 and text[0] == text[-1] and text[0] in "'\"" else text
    if text is None:
        return False if type_name == "bool" else 0.0 if type_name.startswith("float") else 0
    if type_name == "bool":
        return text.lower() in ("true", "1")
    return float(text) if type_name.startswith("float") else int(text, 0)


@functools.cache
def fields(type_name: str) -> tuple[Field, ...]:
    """The fields of `pkg/Name` as `ros_msgs.DEFINITIONS` defines them (constants left out)."""
    package = type_name.split("/")[0]
    out = []
    for line in ros_msgs.DEFINITIONS[type_name].splitlines():
        line = line.strip()
        tokens = line.split()
        if not tokens or (len(tokens) > 1 and "=" in tokens[1]):
            continue  # blank, or a constant `int32 NAME=value`
        match = _FIELD.match(line)
        if match is None:
            raise ValueError(f"{type_name}: cannot parse the field line {line!r}")
        ftype, size = match["type"], match["size"]
        array = None if size is None else int(size) if size else 0
        is_primitive = ftype in _PRIMITIVES or ftype == "string"
        if not is_primitive and "/" not in ftype:
            ftype = f"{package}/{ftype}"
        default = _default(ftype, match["default"]) if is_primitive and array is None else None
        out.append(Field(match["name"], ftype, array, default))
    return tuple(out)


def _flat_type(type_name: str) -> str | None:
    """The one primitive all of a message's leaves share (Point: float64), or None."""
    kinds = set()
    for f in fields(type_name):
        if f.array is not None or f.type == "string":
            return None
        if f.type in _PRIMITIVES:
            kinds.add(f.type)
        else:
            inner = _flat_type(f.type)
            if inner is None:
                return None
            kinds.add(inner)
    return kinds.pop() if len(kinds) == 1 else None


def _leaf_count(type_name: str) -> int:
    return sum(1 if f.type in _PRIMITIVES else _leaf_count(f.type) for f in fields(type_name))


def _run_table(types: list[str]) -> tuple[struct.Struct, ...]:
    """For each starting offset mod 8, the Struct that packs these primitives with CDR padding."""
    table = []
    for start in range(8):
        fmt, offset = "<", start
        for t in types:
            code, size = _PRIMITIVES[t]
            pad = -offset % min(size, 8)
            fmt += "x" * pad + code
            offset += pad + size
        table.append(struct.Struct(fmt))
    return tuple(table)


_U32 = _run_table(["uint32"])


def _string(buf: bytearray, value: Any) -> None:
    data = ("" if value is None else str(value)).encode("utf-8")
    buf += _U32[(len(buf) - 4) & 7].pack(len(data) + 1)
    buf += data
    buf += b"\0"


def _numbers(values: Any, type_name: str) -> np.ndarray:
    """`values` as a flat array of `type_name`, converted as mcap_ros2 converts each value (None:
    the zero default, int() of a float for an integer type), and refused where it refuses (a value
    the type cannot hold), rather than wrapped around or turned into infinity."""
    if isinstance(values, (bytes, bytearray)):
        if type_name not in ("uint8", "byte"):
            raise ValueError(f"bytes given for a {type_name}[] field (only uint8[] and byte[] take bytes)")
        return np.frombuffer(values, dtype=np.uint8)
    dtype = np.dtype(_DTYPES[type_name])
    if type_name == "bool":  # truth values, whatever the array's type
        return (
            (np.asarray(values if isinstance(values, np.ndarray) else [v or False for v in values]) != 0)
            .view(np.uint8)
            .reshape(-1)
        )
    if isinstance(values, np.ndarray) and values.dtype == dtype:
        return values.reshape(-1)
    if dtype.kind == "f":
        if not isinstance(values, np.ndarray):
            values = [0.0 if v is None else v for v in values]
        return _float_array(np.asarray(values, dtype=np.float64).reshape(-1), f"{type_name}[]", dtype)
    info = np.iinfo(dtype)
    if isinstance(values, np.ndarray) and values.dtype.kind in "iu":  # integers to integers: exact in range
        flat = values.reshape(-1)
        if flat.size and (int(flat.min()) < info.min or int(flat.max()) > info.max):
            raise OverflowError(f"a value of a {type_name}[] field is beyond the range of {type_name}")
        return flat.astype(dtype)
    # anything else exactly, as Python's int() converts each value (a float truncated, NaN refused), so
    # that numpy never picks a float type for a mix and rounds a 64-bit value
    exact = [
        0 if v is None else int(v) for v in (values.reshape(-1).tolist() if isinstance(values, np.ndarray) else values)
    ]
    if exact and (min(exact) < info.min or max(exact) > info.max):
        raise OverflowError(f"a value of a {type_name}[] field is beyond the range of {type_name}")
    return np.array(exact, dtype=dtype)


def _float_array(wide: np.ndarray, type_name: str, dtype: np.dtype) -> np.ndarray:
    """float64 values as `dtype`, refusing a finite value that does not fit (float32's range)."""
    if dtype == wide.dtype:  # float64 itself: nothing to convert or refuse
        return wide
    with np.errstate(over="ignore"):  # an overflow is reported below, by name
        out = wide.astype(dtype)
    if np.any(np.isinf(out) & np.isfinite(wide)):
        raise OverflowError(f"a value of a {type_name} field is beyond the range of its {dtype.name}")
    return out


def _primitive_array(buf: bytearray, values: Any, type_name: str, size: int) -> None:
    """A sequence (size 0: a count first) or a fixed-size array of `size` of one primitive type."""
    if type_name == "string":
        items = list(values if values is not None else ())
        if size:
            items = (items + [""] * size)[:size]
        else:
            buf += _U32[(len(buf) - 4) & 7].pack(len(items))
        for s in items:
            _string(buf, s)
        return
    a = _numbers(values if values is not None else (), type_name)
    if size:
        a = np.concatenate([a, np.zeros(max(size - len(a), 0), dtype=a.dtype)])[:size]
    else:
        buf += _U32[(len(buf) - 4) & 7].pack(len(a))
    if len(a):
        align = min(_PRIMITIVES[type_name][1], 8)
        buf += b"\0" * (-(len(buf) - 4) % align)
        buf += a.tobytes()


def _flat_rows(items: np.ndarray, type_name: str, width: int, dtype: np.dtype) -> np.ndarray:
    """An (N, width) array for a sequence of `type_name` messages, or ValueError for another shape."""
    if items.ndim != 2 or items.shape[1] != width:
        raise ValueError(f"an array for a {type_name}[] field must have shape (N, {width}), got {items.shape}")
    if items.dtype == dtype:
        return np.ascontiguousarray(items)
    return _float_array(np.asarray(items, dtype=np.float64), f"{type_name}[]", dtype)


class _Compiler:
    """Writes the source of one `_enc_<n>(buf, m)` function per message type and compiles them together."""

    def __init__(self) -> None:
        self.names: dict[str, str] = {}
        self.sources: list[str] = []
        self._defaults: list[tuple[str, str]] = []  # (table name, function name)
        self._strings: dict[str, str] = {}  # a string's text -> the name of its table
        self.env: dict[str, Any] = {
            "_string": _string,
            "_primitive_array": _primitive_array,
            "_flat_rows": _flat_rows,
            "_with_rows": _with_rows,
            "_Rows": Rows,
            "_U32": _U32,
            "np": np,
        }

    def function(self, type_name: str) -> str:
        if type_name not in self.names:
            name = f"_enc_{len(self.names)}"
            self.names[type_name] = name
            self.sources.append(self._source(type_name, name))
        return self.names[type_name]

    def _source(self, type_name: str, name: str) -> str:
        lines: list[str] = []
        run: list[tuple[str, str]] = []  # (primitive, value expression) waiting to be packed
        counter = [0]

        def var() -> str:
            counter[0] += 1
            return f"v{counter[0]}"

        def flush(ind: str) -> None:
            if run:
                table = f"_R{len(self.env)}"
                self.env[table] = _run_table([t for t, _ in run])
                lines.append(f"{ind}buf += {table}[(len(buf) - 4) & 7].pack({', '.join(e for _, e in run)})")
                run.clear()

        def emit(message_type: str, src: str, ind: str) -> None:
            message_fields = fields(message_type)
            if not message_fields:  # ROS 2's structure_needs_at_least_one_member
                run.append(("uint8", "0"))
            for f in message_fields:
                get = f"{src}.get({f.name!r})"
                if f.array is None and f.type in _PRIMITIVES:  # None is the default, as for mcap_ros2
                    value = var()
                    cast = "int" if _PRIMITIVES[f.type][0] not in "?fd" else ""
                    run.append((f.type, f"({f.default!r} if ({value} := {get}) is None else {cast}({value}))"))
                elif f.array is None and f.type == "string":  # inline: a Marker has seven, most absent
                    flush(ind)
                    text = var()
                    lines.append(f"{ind}{text} = {get}")
                    lines.append(f"{ind}if {text} is None:")
                    lines.append(f"{ind}    buf += {self.string_table(f.default)}[(len(buf) - 4) & 7]")
                    lines.append(f"{ind}else:")
                    lines.append(f"{ind}    {text} = str({text}).encode('utf-8')")
                    lines.append(f"{ind}    buf += _U32[(len(buf) - 4) & 7].pack(len({text}) + 1)")
                    lines.append(f"{ind}    buf += {text}")
                    lines.append(f"{ind}    buf += b'\\0'")
                elif f.array is None:  # a message: absent (None or empty), its defaults' bytes at once
                    flush(ind)
                    inner = var()
                    lines.append(f"{ind}{inner} = {get}")
                    lines.append(f"{ind}if not {inner}:")
                    lines.append(f"{ind}    buf += {self.defaults(f.type)}[(len(buf) - 4) & 7]")
                    lines.append(f"{ind}else:")
                    emit(f.type, inner, ind + "    ")
                    flush(ind + "    ")
                elif f.type in _PRIMITIVES or f.type == "string":
                    flush(ind)
                    values = var()
                    lines.append(f"{ind}{values} = {get}")
                    if f.array == 0:  # an empty sequence is its count alone
                        lines.append(f"{ind}if {values} is None or len({values}) == 0:")
                        lines.append(f"{ind}    buf += _U32[(len(buf) - 4) & 7].pack(0)")
                        lines.append(f"{ind}else:")
                        lines.append(f"{ind}    _primitive_array(buf, {values}, {f.type!r}, 0)")
                    elif f.type in _PRIMITIVES:  # absent: its zeros, as _primitive_array writes them, at once
                        align, size = min(_PRIMITIVES[f.type][1], 8), _PRIMITIVES[f.type][1]
                        lines.append(f"{ind}if {values} is None:")
                        lines.append(f"{ind}    buf += b'\\0' * (-(len(buf) - 4) % {align})")
                        lines.append(f"{ind}    buf += b'\\0' * {size * f.array}")
                        lines.append(f"{ind}else:")
                        lines.append(f"{ind}    _primitive_array(buf, {values}, {f.type!r}, {f.array})")
                    else:
                        lines.append(f"{ind}_primitive_array(buf, {values}, {f.type!r}, {f.array})")
                else:
                    flush(ind)
                    lines.append(f"{ind}{self.sequence(f.type, f.array)}(buf, {get})")

        emit(type_name, "m", "")
        flush("")
        body = "\n".join(f"    {line}" for line in lines) or "    pass"
        return f"def {name}(buf, m):\n{body}\n"

    def sequence(self, type_name: str, size: int) -> str:
        """The name of a function writing a sequence (size 0) or fixed array of `type_name` messages."""
        key = f"{type_name}[{size}]"
        if key not in self.names:
            name = f"_seq_{len(self.names)}"
            self.names[key] = name
            element = self.function(type_name)
            flat = _flat_type(type_name)
            if size:
                lines = ["items = () if items is None else items"]
            else:  # absent: the count 0 alone
                lines = ["if items is None:", "    buf += _U32[(len(buf) - 4) & 7].pack(0)", "    return"]
            if flat is not None and flat.startswith("float") and not size:  # (N, F) floats, at once
                width, align = _leaf_count(type_name), min(_PRIMITIVES[flat][1], 8)
                dtype = f"_DT_{flat}"
                self.env[dtype] = np.dtype(_DTYPES[flat])
                lines += [
                    "if isinstance(items, np.ndarray):",
                    f"    a = _flat_rows(items, {type_name!r}, {width}, {dtype})",
                    "    buf += _U32[(len(buf) - 4) & 7].pack(len(a))",
                    "    if len(a):",
                    f"        buf += b'\\0' * (-(len(buf) - 4) % {align})",
                    "        buf += a.tobytes()",
                    "    return",
                ]
            if size:
                lines += ["items = list(items)", f"items = (items + [_EMPTY] * {size})[:{size}]"]
            else:  # a scan for blocks at C speed, so that a plain list pays next to nothing for them
                lines += [
                    "if _Rows in map(type, items):",
                    f"    _with_rows(buf, items, {element}, {type_name!r})",
                    "    return",
                    "buf += _U32[(len(buf) - 4) & 7].pack(len(items))",
                ]
            lines += ["for item in items:", f"    {element}(buf, item or _EMPTY)"]
            body = "\n".join(f"    {line}" for line in lines)
            self.sources.append(f"def {name}(buf, items):\n{body}\n")
        return self.names[key]

    def string_table(self, text: str) -> str:
        """The name of the table, by starting offset mod 8, of the bytes of the string `text`."""
        if text not in self._strings:
            data = text.encode("utf-8")
            self._strings[text] = name = f"_S{len(self.env)}"
            self.env[name] = tuple(_U32[start].pack(len(data) + 1) + data + b"\0" for start in range(8))
        return self._strings[text]

    def defaults(self, type_name: str) -> str:
        """The name of the table, by starting offset mod 8, of the bytes of an empty `type_name` message
        (filled in by `compile`, from that type's own function)."""
        key = f"{type_name}()"
        if key not in self.names:
            self.names[key] = f"_D{len(self.names)}"
            self._defaults.append((self.names[key], self.function(type_name)))
        return self.names[key]

    def compile(self) -> dict[str, Any]:
        self.env["_EMPTY"] = {}
        exec(compile("\n".join(self.sources), "<twin.cdr>", "exec"), self.env)  # the source written above
        for table, function in self._defaults:
            rows = []
            for start in range(8):
                buf = bytearray(HEADER + b"\0" * start)
                self.env[function](buf, {})
                rows.append(bytes(buf[len(HEADER) + start :]))
            self.env[table] = tuple(rows)
        return self.env


def _short(type_name: str) -> str:
    """`pkg/Name` of `pkg/Name` or `pkg/msg/Name`, or KeyError for a type without a definition."""
    short = ros_msgs.schema_name(type_name).replace("/msg/", "/")
    if short not in ros_msgs.DEFINITIONS:
        known = sorted(ros_msgs.DEFINITIONS)
        raise KeyError(f"no message definition for {type_name!r}; twin.ros_msgs.DEFINITIONS has {known}")
    return short


@functools.cache
def _encode_into(short: str) -> Callable[[bytearray, dict[str, Any]], None]:
    """The compiled function that appends a `short` message (no header) to a buffer."""
    compiler = _Compiler()
    name = compiler.function(short)
    return compiler.compile()[name]


@functools.cache
def encoder(type_name: str) -> Encoder:
    """The CDR encoder of `pkg/Name` (or `pkg/msg/Name`): message dict -> bytes, header included."""
    encode_into = _encode_into(_short(type_name))

    def encode(message: dict[str, Any]) -> bytes:
        buf = bytearray(HEADER)
        encode_into(buf, message)
        return bytes(buf)

    return encode


# --------------------------------------------------------------------------------------------
# Rows: many messages that differ from one template only in some primitive leaves
# --------------------------------------------------------------------------------------------


def _leaf(type_name: str, path: str) -> Field:
    """The primitive field at dotted `path` in `type_name`, through message fields that are not arrays;
    ValueError for any other path: a string's length, or a sequence's count, would move what follows."""
    current: Field | None = None
    message = type_name
    for name in path.split("."):
        if current is not None:
            if current.type in _PRIMITIVES or current.type == "string" or current.array is not None:
                raise ValueError(f"{type_name}: {path!r} goes through {current.name!r}, which is not a message")
            message = current.type
        current = next((f for f in fields(message) if f.name == name), None)
        if current is None:
            raise ValueError(f"{type_name}: {path!r}: {message} has no field {name!r}")
    assert current is not None  # a path has at least one name
    if current.array is not None or current.type not in _PRIMITIVES:
        kind = "an array" if current.array is not None else "a string" if current.type == "string" else "a message"
        raise ValueError(f"{type_name}: {path!r} is {kind}, not a primitive leaf; only those can vary by row")
    return current


def _set(message: dict[str, Any] | None, keys: list[str], value: Any) -> dict[str, Any]:
    """A copy of `message` with the leaf at `keys` set to `value` (the template itself left alone)."""
    out = dict(message or {})
    out[keys[0]] = value if len(keys) == 1 else _set(out.get(keys[0]), keys[1:], value)
    return out


def _column(values: Any, leaf: Field) -> np.ndarray:
    """A row column as `leaf`'s little-endian values, converted and range-checked as the message's own
    function converts one value: None is the field's default, int() for an integer type, a value its
    type cannot hold refused."""
    dtype = _NUMPY.get(leaf.type)  # None for a bool, whose values are always converted
    if dtype is not None and type(values) is np.ndarray and values.ndim == 1 and values.dtype == dtype:
        return np.ascontiguousarray(values)  # the common case, at once
    if isinstance(values, np.ndarray) and values.dtype == object:
        values = values.tolist()
    if not isinstance(values, np.ndarray):
        values = [leaf.default if v is None else v for v in values]
    if np.ndim(values) != 1:
        raise ValueError(f"a row column must be one value a row, got shape {np.shape(values)}")
    return np.ascontiguousarray(_numbers(values, leaf.type))


@dataclass(frozen=True)
class _Table:
    """The bytes of `capacity` template rows written from one starting offset mod 8, and where in them
    each row's varying bytes lie: `index[r]` the positions of row r's leaves' bytes, in path order."""

    capacity: int
    template: np.ndarray  # uint8, the rows one after another
    ends: np.ndarray  # ends[r]: the end of row r-1 (ends[0] = 0)
    index: np.ndarray  # (capacity, bytes of the varying leaves), int64


class RowLayout:
    """Messages of `type_name` equal to `template` except at `paths` (dotted primitive leaves, e.g.
    "pose.position.x"), built once and used for many `rows` blocks.

    For each of the 8 starting offsets mod 8 (CDR alignment counts from the end of the encapsulation
    header) it keeps the template's bytes and each leaf's offset in them. The offsets are found with
    the message's own compiled function rather than by a second copy of the layout rules: the template
    is encoded with a leaf set to two values that differ in every byte, and exactly that leaf's size
    of contiguous bytes must differ between the two, with equal lengths. That is exact: the path runs
    through message fields only (no sequence count or string length depends on the leaf, and `_leaf`
    refuses any other path), so the leaf's value decides its own bytes and nothing else's, and its
    position, which depends only on what precedes it, is the first differing byte. The check is made,
    not assumed, for every leaf at every offset.
    """

    def __init__(self, type_name: str, template: dict[str, Any], paths: list[str]) -> None:
        self.type_name = _short(type_name)
        self.paths = tuple(paths)
        if not self.paths:
            raise ValueError(f"{self.type_name}: a row layout needs at least one varying path")
        self._leaves = tuple(_leaf(self.type_name, p) for p in self.paths)
        encode_into = _encode_into(self.type_name)

        def at(start: int, message: dict[str, Any]) -> np.ndarray:
            buf = bytearray(HEADER + b"\0" * start)
            encode_into(buf, message)
            return np.frombuffer(bytes(buf[len(HEADER) + start :]), dtype=np.uint8)

        # per starting offset mod 8: (the template's bytes, each leaf's byte offset in them)
        self._phases: list[tuple[np.ndarray, list[int]]] = []
        for start in range(8):
            base = at(start, template)
            offsets = [
                self._offset(start, base, path, leaf, template, at) for path, leaf in zip(self.paths, self._leaves)
            ]
            self._phases.append((base, offsets))
        self._sizes = [_PRIMITIVES[leaf.type][1] for leaf in self._leaves]
        self._tables: dict[int, _Table] = {}

    def _offset(self, start: int, base: np.ndarray, path: str, leaf: Field, template: dict[str, Any], at: Any) -> int:
        size = _PRIMITIVES[leaf.type][1]
        if leaf.type == "bool":
            a, b = False, True
        else:  # bytes 0x11... and 0x22...: finite normal numbers for the float types, in range for the integers
            a, b = (np.frombuffer(bytes([k]) * size, dtype=_DTYPES[leaf.type])[0].item() for k in (0x11, 0x22))
        keys = path.split(".")
        one, two = at(start, _set(template, keys, a)), at(start, _set(template, keys, b))
        differ = np.flatnonzero(one != two) if len(one) == len(two) == len(base) else None
        if differ is None or len(differ) != size or differ[-1] - differ[0] != size - 1:
            raise AssertionError(f"{self.type_name}: the bytes of {path!r} are not where a leaf's would be")
        return int(differ[0])

    def rows(self, columns: list[Any]) -> Rows:
        """A block of N messages: `columns` holds one array-like of N values per path, in path order."""
        if len(columns) != len(self.paths):
            raise ValueError(f"{len(self.paths)} columns expected ({', '.join(self.paths)}), got {len(columns)}")
        converted = [self._column(values, path, leaf) for values, path, leaf in zip(columns, self.paths, self._leaves)]
        n = len(converted[0])
        if any(len(c) != n for c in converted):
            raise ValueError(f"row columns of different lengths: {[len(c) for c in converted]}")
        return Rows(self, n, np.concatenate([c.view(np.uint8).reshape(n, c.itemsize) for c in converted], axis=1))

    def _column(self, values: Any, path: str, leaf: Field) -> np.ndarray:
        try:
            return _column(values, leaf)
        except (OverflowError, ValueError) as e:  # which column, then what of it
            raise type(e)(f"{self.type_name} rows, {path!r}: {e}") from None

    def table(self, start: int, n: int) -> _Table:
        """The template rows from offset `start` mod 8, for at least n rows (grown by doubling)."""
        table = self._tables.get(start)
        if table is None or table.capacity < n:
            table = self._build(start, max(n, 2 * table.capacity if table else 16))
            self._tables[start] = table
        return table

    def _build(self, start: int, capacity: int) -> _Table:
        chunks, ends, index = [], [0], []
        for _ in range(capacity):
            base, offsets = self._phases[(start + ends[-1]) & 7]
            index.append([ends[-1] + o + k for o, size in zip(offsets, self._sizes) for k in range(size)])
            chunks.append(base)
            ends.append(ends[-1] + len(base))
        return _Table(
            capacity, np.concatenate(chunks), np.array(ends), np.array(index, dtype=np.int64).reshape(capacity, -1)
        )


class Rows:
    """N messages of one `RowLayout`, their varying leaves' bytes (N, B) in path order; an item of a
    sequence of messages in a dict given to an encoder, standing for its N elements in order."""

    __slots__ = ("layout", "n", "data")

    def __init__(self, layout: RowLayout, n: int, data: np.ndarray) -> None:
        self.layout, self.n, self.data = layout, n, data

    def __len__(self) -> int:
        return self.n

    def __bool__(self) -> bool:  # an empty block is still a block, never an absent message
        return True

    def get(self, name: str) -> Any:
        # what a message's function asks of its value: a block given anywhere but a sequence
        raise TypeError(f"rows of {self.layout.type_name} stand for messages only in a sequence (T[]) field")

    def write(self, buf: bytearray, type_name: str) -> None:
        """Append the N messages at the buffer's end (`type_name`: the sequence's element type)."""
        if type_name != self.layout.type_name:
            raise ValueError(f"rows of {self.layout.type_name} given for a sequence of {type_name}")
        if not self.n:
            return
        table = self.layout.table((len(buf) - 4) & 7, self.n)
        out = table.template[: table.ends[self.n]].copy()
        out[table.index[: self.n]] = self.data
        buf += out.data


def _with_rows(buf: bytearray, items: Any, element: Callable[[bytearray, Any], None], type_name: str) -> None:
    """A sequence of `type_name` messages whose items are message dicts or `Rows` blocks."""
    buf += _U32[(len(buf) - 4) & 7].pack(sum(item.n if type(item) is Rows else 1 for item in items))
    for item in items:
        if type(item) is Rows:
            item.write(buf, type_name)
        else:
            element(buf, item or {})
