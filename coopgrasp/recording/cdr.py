"""Vectorised CDR encoding of fixed-layout ROS 2 messages.

A message whose strings and array lengths are the same every time (a frame id, joint names,
a TF message with the same frames each tick) has the same byte layout every time. `FixedLayout`
computes that layout once from a prototype message (CDR little-endian, alignment counted after
the 4-byte encapsulation header, as ROS 2 and mcap-ros2-support do) and encodes a whole batch
with numpy: one column assignment per numeric field instead of one Python call per message.
A test proves the bytes identical to mcap-ros2-support's encoder for every type the log uses.

Numeric fields are named by their dotted path, array items by index: 'header.stamp.sec',
'position.2', 'transforms.3.transform.rotation.w'.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from coopgrasp.recording.ros2msg import DEFINITIONS

_PRIMITIVES: dict[str, str] = {
    "bool": "u1",
    "byte": "u1",
    "char": "u1",
    "int8": "i1",
    "uint8": "u1",
    "int16": "<i2",
    "uint16": "<u2",
    "int32": "<i4",
    "uint32": "<u4",
    "int64": "<i8",
    "uint64": "<u8",
    "float32": "<f4",
    "float64": "<f8",
}
_FIELD = re.compile(r"^\s*([\w/]+)(\[\d*\])?\s+(\w+)(\s*=.*)?")
ENCAPSULATION = b"\x00\x01\x00\x00"  # CDR little-endian


def _fields(msg_type: str) -> list[tuple[str, bool, str]]:
    """(type, is_sequence, name) of each field of a definition; constants and comments skipped."""
    out = []
    for line in DEFINITIONS[msg_type].splitlines():
        m = _FIELD.match(line.split("#", 1)[0])
        if not m or m.group(4):
            continue
        if m.group(2) not in (None, "[]"):
            raise ValueError(f"{msg_type}.{m.group(3)}: fixed-size arrays are not supported")
        out.append((m.group(1), m.group(2) == "[]", m.group(3)))
    return out


def _qualified(ftype: str, owner: str) -> str:
    return ftype if "/" in ftype else f"{owner.split('/')[0]}/{ftype}"


class FixedLayout:
    """The byte layout of one message type, fixed by a prototype's strings and array lengths.

    `prototype` is a nested dict: strings give their fixed values, lists their fixed lengths
    (items are prototypes of nested messages, strings, or any number); numeric leaves may be
    left out (they are columns of `encode`).
    """

    def __init__(self, msg_type: str, prototype: dict[str, Any] | None = None) -> None:
        self.msg_type = msg_type
        template = bytearray()
        names: list[str] = []
        formats: list[str] = []
        offsets: list[int] = []

        def align(size: int) -> None:
            template.extend(b"\x00" * ((-len(template)) % size))

        def primitive(ftype: str, path: str) -> None:
            size = np.dtype(_PRIMITIVES[ftype]).itemsize
            align(size)
            names.append(path)
            formats.append(_PRIMITIVES[ftype])
            offsets.append(4 + len(template))
            template.extend(b"\x00" * size)

        def string(value: Any, path: str) -> None:
            if not isinstance(value, str):
                raise ValueError(f"{msg_type}: give the fixed value of string '{path}'")
            raw = value.encode() + b"\x00"
            align(4)
            template.extend(len(raw).to_bytes(4, "little") + raw)

        def one(ftype: str, owner: str, value: Any, path: str) -> None:
            if ftype in _PRIMITIVES:
                primitive(ftype, path)
            elif ftype == "string":
                string(value, path)
            else:
                walk(_qualified(ftype, owner), value if isinstance(value, dict) else {}, path + ".")

        def walk(t: str, proto: dict[str, Any], prefix: str) -> None:
            for ftype, seq, fname in _fields(t):
                path = f"{prefix}{fname}"
                value = proto.get(fname)
                if not seq:
                    one(ftype, t, value, path)
                    continue
                if not isinstance(value, list):
                    raise ValueError(f"{msg_type}: give the fixed length of sequence '{path}'")
                align(4)
                template.extend(len(value).to_bytes(4, "little"))
                for i, item in enumerate(value):
                    one(ftype, t, item, f"{path}.{i}")

        walk(msg_type, prototype or {}, "")
        self.template = ENCAPSULATION + bytes(template)
        self.size = len(self.template)
        self.fields = names
        self.dtype = np.dtype(
            {"names": names, "formats": formats, "offsets": offsets, "itemsize": self.size}
        )

    def encode(self, columns: dict[str, Any], n: int) -> bytes:
        """`n` messages back to back; each column is a length-n array or a scalar (bytes)."""
        raw = np.frombuffer(self.template * n, dtype=np.uint8).copy()
        rows = raw.view(self.dtype)
        for name, value in columns.items():
            rows[name] = value
        return raw.tobytes()

    def decode(self, data: bytes) -> np.ndarray:
        """Messages back to back -> a structured array with one row per message."""
        return np.frombuffer(data, dtype=self.dtype)

    def split(self, data: bytes) -> list[bytes]:
        """Cut an `encode()` result into one bytes object per message."""
        s = self.size
        return [data[i : i + s] for i in range(0, len(data), s)]
