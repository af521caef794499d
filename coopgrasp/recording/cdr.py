"""Vectorised CDR encoding of fixed-layout ROS 2 messages.

A message whose fields are all primitives, nested messages of primitives, or strings whose value
is fixed per topic (a frame id) has the same byte layout every time. `FixedLayout` computes that
layout once (CDR little-endian, alignment counted after the 4-byte encapsulation header, as
ROS 2 and mcap-ros2-support do) and encodes a whole batch of messages with numpy: one column
assignment per field instead of one Python call per message. A test proves the bytes identical
to mcap-ros2-support's encoder.
"""

from __future__ import annotations

import re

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


def _fields(msg_type: str) -> list[tuple[str, str]]:
    """(type, name) of each field of a definition, constants and comments skipped."""
    out = []
    for line in DEFINITIONS[msg_type].splitlines():
        line = line.split("#", 1)[0]
        m = _FIELD.match(line)
        if not m or m.group(4):
            continue
        if m.group(2):
            raise ValueError(f"{msg_type}.{m.group(3)} is an array: not a fixed layout")
        out.append((m.group(1), m.group(3)))
    return out


class FixedLayout:
    """The byte layout of one message type with fixed strings, e.g. {'header.frame_id': 'w'}."""

    def __init__(self, msg_type: str, strings: dict[str, str]) -> None:
        self.msg_type = msg_type
        template = bytearray()
        names: list[str] = []
        formats: list[str] = []
        offsets: list[int] = []
        used: set[str] = set()

        def align(size: int) -> None:
            pad = (-len(template)) % size
            template.extend(b"\x00" * pad)

        def walk(t: str, prefix: str) -> None:
            for ftype, fname in _fields(t):
                path = f"{prefix}{fname}"
                if ftype in _PRIMITIVES:
                    size = np.dtype(_PRIMITIVES[ftype]).itemsize
                    align(size)
                    names.append(path)
                    formats.append(_PRIMITIVES[ftype])
                    offsets.append(4 + len(template))
                    template.extend(b"\x00" * size)
                elif ftype == "string":
                    if path not in strings:
                        raise ValueError(f"{msg_type}: give the fixed value of string '{path}'")
                    used.add(path)
                    raw = strings[path].encode() + b"\x00"
                    align(4)
                    template.extend(len(raw).to_bytes(4, "little") + raw)
                else:
                    walk(ftype if "/" in ftype else f"{t.split('/')[0]}/{ftype}", path + ".")

        walk(msg_type, "")
        if set(strings) - used:
            raise ValueError(f"{msg_type} has no string field(s) {sorted(set(strings) - used)}")
        self.template = ENCAPSULATION + bytes(template)
        self.size = len(self.template)
        self.fields = names
        self.dtype = np.dtype(
            {"names": names, "formats": formats, "offsets": offsets, "itemsize": self.size}
        )

    def encode(self, columns: dict[str, np.ndarray | float | int], n: int) -> bytes:
        """`n` messages back to back; each column is a length-n array or a scalar (bytes)."""
        raw = np.frombuffer(self.template * n, dtype=np.uint8).copy()
        rows = raw.view(self.dtype)
        for name in self.fields:
            value = columns.get(name)
            if value is not None:
                rows[name] = value
        return raw.tobytes()

    def split(self, data: bytes) -> list[bytes]:
        """Cut an `encode()` result into one bytes object per message."""
        s = self.size
        return [data[i : i + s] for i in range(0, len(data), s)]
