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
  in field order.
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
    # integers exactly, as Python's int() converts each value (a float truncated, NaN refused), so that
    # numpy never picks a float type for a mix and rounds a 64-bit value
    if isinstance(values, np.ndarray) and values.dtype.kind in "iu":
        exact = values.reshape(-1).tolist()
    else:
        exact = [
            0 if v is None else int(v)
            for v in (values.reshape(-1).tolist() if isinstance(values, np.ndarray) else values)
        ]
    info = np.iinfo(dtype)
    if exact and (min(exact) < info.min or max(exact) > info.max):
        raise OverflowError(f"a value of a {type_name}[] field is beyond the range of {type_name}")
    return np.array(exact, dtype=dtype)


def _float_array(wide: np.ndarray, type_name: str, dtype: np.dtype) -> np.ndarray:
    """float64 values as `dtype`, refusing a finite value that does not fit (float32's range)."""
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


def _flat_rows(items: np.ndarray, type_name: str, width: int, dtype: str) -> np.ndarray:
    """An (N, width) array for a sequence of `type_name` messages, or ValueError for another shape."""
    if items.ndim != 2 or items.shape[1] != width:
        raise ValueError(f"an array for a {type_name}[] field must have shape (N, {width}), got {items.shape}")
    if items.dtype == np.dtype(dtype):
        return np.ascontiguousarray(items)
    return _float_array(np.asarray(items, dtype=np.float64), f"{type_name}[]", np.dtype(dtype))


class _Compiler:
    """Writes the source of one `_enc_<n>(buf, m)` function per message type and compiles them together."""

    def __init__(self) -> None:
        self.names: dict[str, str] = {}
        self.sources: list[str] = []
        self._defaults: list[tuple[str, str]] = []  # (table name, function name)
        self.env: dict[str, Any] = {
            "_string": _string,
            "_primitive_array": _primitive_array,
            "_flat_rows": _flat_rows,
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
                elif f.array is None and f.type == "string":  # inline: a Marker has seven
                    flush(ind)
                    text = var()
                    lines.append(f"{ind}{text} = {get}")
                    lines.append(f"{ind}{text} = ({f.default!r} if {text} is None else str({text})).encode('utf-8')")
                    lines.append(f"{ind}buf += _U32[(len(buf) - 4) & 7].pack(len({text}) + 1)")
                    lines.append(f"{ind}buf += {text}")
                    lines.append(f"{ind}buf += b'\\0'")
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
            lines = ["items = () if items is None else items"]
            if flat is not None and flat.startswith("float") and not size:  # (N, F) floats, at once
                width, dtype, align = _leaf_count(type_name), _DTYPES[flat], min(_PRIMITIVES[flat][1], 8)
                lines += [
                    "if isinstance(items, np.ndarray):",
                    f"    a = _flat_rows(items, {type_name!r}, {width}, {dtype!r})",
                    "    buf += _U32[(len(buf) - 4) & 7].pack(len(a))",
                    "    if len(a):",
                    f"        buf += b'\\0' * (-(len(buf) - 4) % {align})",
                    "        buf += a.tobytes()",
                    "    return",
                ]
            if size:
                lines += ["items = list(items)", f"items = (items + [_EMPTY] * {size})[:{size}]"]
            else:
                lines += ["buf += _U32[(len(buf) - 4) & 7].pack(len(items))"]
            lines += ["for item in items:", f"    {element}(buf, item or _EMPTY)"]
            body = "\n".join(f"    {line}" for line in lines)
            self.sources.append(f"def {name}(buf, items):\n{body}\n")
        return self.names[key]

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


@functools.cache
def encoder(type_name: str) -> Encoder:
    """The CDR encoder of `pkg/Name` (or `pkg/msg/Name`): message dict -> bytes, header included."""
    short = ros_msgs.schema_name(type_name).replace("/msg/", "/")
    if short not in ros_msgs.DEFINITIONS:
        known = sorted(ros_msgs.DEFINITIONS)
        raise KeyError(f"no message definition for {type_name!r}; twin.ros_msgs.DEFINITIONS has {known}")
    compiler = _Compiler()
    name = compiler.function(short)
    encode_into = compiler.compile()[name]

    def encode(message: dict[str, Any]) -> bytes:
        buf = bytearray(HEADER)
        encode_into(buf, message)
        return bytes(buf)

    return encode
