"""A damage-tolerant linear scan of an MCAP file: every intact record, and what was not.

mcap's own readers stop at the first bad record and trust what they read: a flipped byte in a
chunk's compressed data can come out as a message 800 s in the future. This scan checks each
record's structure, each chunk's decompressed size and CRC32 (and each attachment's CRC), skips
a damaged record, and finds the next intact chunk by searching forward for one whose header,
lengths and CRC all agree, so one bad chunk costs only its own messages. The summary section
(channels and statistics) is used only when its CRC holds.

Decompression is bounded: a chunk is never inflated past the uncompressed size it declares
(zstd's and lz4's own frame headers are not trusted for that), and one scan inflates at most
`INFLATION_RATIO` bytes per byte of the file (or `INFLATION_FLOOR_BYTES`, whichever is more),
charged before each chunk is decompressed: a file beyond that raises `DecompressionBombError`
(coopgrasp's logs inflate about 4x; a 22 KB file declaring 256 MiB is refused unread).

Format: https://mcap.dev/spec (records: opcode u8, length u64, content; little-endian).
"""

from __future__ import annotations

import mmap
import struct
import zlib
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = (
    0x01,
    0x02,
    0x03,
    0x04,
    0x05,
    0x06,
)
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_ATTACHMENT, OP_ATTACHMENT_INDEX = 0x07, 0x08, 0x09, 0x0A
OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = (
    0x0B,
    0x0C,
    0x0D,
    0x0E,
    0x0F,
)
_KNOWN = frozenset(range(0x01, 0x10))
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_RECORD = struct.Struct("<BQ")
_CHUNK_HEAD = struct.Struct("<QQQI")
_MESSAGE = struct.Struct("<HIQQ")
#: Largest chunk (decompressed) believed: coopgrasp writes at most 256 KiB; other writers ~MBs.
MAX_CHUNK_BYTES = 256 * 1024 * 1024
#: Most bytes one scan inflates per byte of the file: coopgrasp's logs inflate about 4x (13x
#: for their most compressible chunk, measured); 100x leaves room for other writers' data.
INFLATION_RATIO = 100
#: ... or this many bytes, whichever is more (a small file holding one large foreign chunk).
INFLATION_FLOOR_BYTES = 16 * 1024 * 1024
_COMPRESSIONS = ("", "zstd", "lz4")


class NotMcapError(ValueError):
    """The file does not start with the MCAP magic: it is not an MCAP log at all."""


class DecompressionBombError(ValueError):
    """The file's chunks declare far more uncompressed bytes than any log of its size holds
    (more than `INFLATION_RATIO` times the file): refused before they are inflated."""


class InflateError(ValueError):
    """A chunk's compressed data does not decompress to the size it declares."""


class _Bad(Exception):
    """A record whose structure does not hold."""


class InflationBudget:
    """The bytes one read of a file may still inflate: `INFLATION_RATIO` times its size, or
    `INFLATION_FLOOR_BYTES`, whichever is more. `charge` before each decompression."""

    def __init__(self, file_bytes: int, name: object = "the file") -> None:
        self.file_bytes = file_bytes
        self.limit = max(INFLATION_FLOOR_BYTES, INFLATION_RATIO * file_bytes)
        self.spent = 0  # bytes charged so far (declared sizes)
        self.name = name
        # the chunk charged last: a resync verifies the chunk it finds, which the scan then
        # reads again (one chunk, charged once)
        self._last = -1

    def grow(self, file_bytes: int) -> None:
        """The file has grown to `file_bytes` (a log still being written)."""
        self.file_bytes = max(self.file_bytes, file_bytes)
        self.limit = max(self.limit, INFLATION_RATIO * self.file_bytes)

    def charge(self, size: int, where: int) -> None:
        """Account for a chunk at byte `where` declaring `size` bytes uncompressed; raises
        DecompressionBombError once the total would pass the limit (nothing is inflated)."""
        if where == self._last:
            return
        self._last = where
        self.spent += size
        if self.spent > self.limit:
            raise DecompressionBombError(
                f"{self.name}: its chunks declare more than {_mib(self.limit)} uncompressed "
                f"(the chunk at byte {where} alone {_mib(size)}) from a file of "
                f"{self.file_bytes} bytes, over {INFLATION_RATIO}x its size: refused as a "
                "decompression bomb (a real log inflates about 4x)"
            )


def _mib(n: int) -> str:
    return f"{n / 2**20:.1f} MiB"


def inflate(compression: str, raw: bytes | memoryview, size: int) -> bytes:
    """A chunk's records from its compressed bytes, never more than its declared `size`
    (bytes): zstd's frame may state its own content size, which its one-shot decompressor
    allocates whatever the limit, so a frame stating another size is refused unread; lz4
    decompresses into at most size + 1 bytes. Raises InflateError when the result is not
    `size` bytes (the chunk is damaged, or lies about its size)."""
    try:
        if compression == "zstd":
            import zstandard

            stated = zstandard.frame_content_size(raw)
            if stated not in (-1, size):
                raise InflateError("the chunk's zstd frame states another size")
            data = zstandard.ZstdDecompressor().decompress(raw, max_output_size=max(size, 1))
        elif compression == "lz4":
            import lz4.frame

            data = lz4.frame.LZ4FrameDecompressor().decompress(raw, max_length=size + 1)
        elif len(raw) == size:
            data = bytes(raw)
        else:
            raise InflateError("chunk decompresses to the wrong size")
    except InflateError:
        raise
    except Exception as exc:  # zstd and lz4 raise their own errors for damaged frames
        raise InflateError(f"chunk does not decompress ({type(exc).__name__})") from None
    if len(data) != size:
        raise InflateError("chunk decompresses to the wrong size")
    return data


@dataclass(frozen=True)
class Schema:
    id: int
    name: str
    encoding: str
    data: bytes


@dataclass(frozen=True)
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class Message:
    channel_id: int
    sequence: int
    log_time: int
    publish_time: int
    data: bytes


@dataclass(frozen=True)
class Metadata:
    name: str
    metadata: dict[str, str]


@dataclass(frozen=True)
class Attachment:
    log_time: int
    create_time: int
    name: str
    media_type: str
    data: bytes


@dataclass
class ScanReport:
    """What a scan found besides the records: the damage, the summary, the header."""

    size: int = 0  # file size in bytes
    profile: str = ""
    library: str = ""
    damage: list[str] = field(default_factory=list)  # what was skipped, one line each
    dropped_bytes: int = 0  # bytes not read as intact records
    finalized: bool = False  # an intact summary section and footer
    summary_messages: int | None = None  # message count the summary states
    summary_channel_counts: dict[int, int] = field(default_factory=dict)  # channel -> count

    @property
    def intact(self) -> bool:
        """Nothing was skipped."""
        return not self.damage


def _str(buf: bytes | memoryview, pos: int, end: int) -> tuple[str, int]:
    if pos + 4 > end:
        raise _Bad("string length past the record")
    (n,) = _U32.unpack_from(buf, pos)
    stop = pos + 4 + n
    if stop > end:
        raise _Bad("string past the record")
    try:
        return bytes(buf[pos + 4 : stop]).decode(), stop
    except UnicodeDecodeError:
        raise _Bad("string is not UTF-8") from None


def _bytes32(buf: bytes | memoryview, pos: int, end: int) -> tuple[bytes, int]:
    if pos + 4 > end:
        raise _Bad("length past the record")
    (n,) = _U32.unpack_from(buf, pos)
    if pos + 4 + n > end:
        raise _Bad("data past the record")
    return bytes(buf[pos + 4 : pos + 4 + n]), pos + 4 + n


def _map(buf: bytes | memoryview, pos: int, end: int) -> tuple[dict[str, str], int]:
    if pos + 4 > end:
        raise _Bad("map length past the record")
    (n,) = _U32.unpack_from(buf, pos)
    stop = pos + 4 + n
    if stop > end:
        raise _Bad("map past the record")
    out: dict[str, str] = {}
    p = pos + 4
    while p < stop:
        k, p = _str(buf, p, stop)
        v, p = _str(buf, p, stop)
        out[k] = v
    if p != stop:
        raise _Bad("map entries overrun")
    return out, stop


def _exact(p: int, end: int) -> None:
    if p != end:
        raise _Bad("record length disagrees with its fields")


def parse_schema(buf: bytes | memoryview, pos: int, end: int) -> Schema:
    if pos + 2 > end:
        raise _Bad("short schema")
    (sid,) = _U16.unpack_from(buf, pos)
    name, p = _str(buf, pos + 2, end)
    encoding, p = _str(buf, p, end)
    data, p = _bytes32(buf, p, end)
    _exact(p, end)
    return Schema(sid, name, encoding, data)


def parse_channel(buf: bytes | memoryview, pos: int, end: int) -> Channel:
    if pos + 4 > end:
        raise _Bad("short channel")
    (cid,), (sid,) = _U16.unpack_from(buf, pos), _U16.unpack_from(buf, pos + 2)
    topic, p = _str(buf, pos + 4, end)
    encoding, p = _str(buf, p, end)
    meta, p = _map(buf, p, end)
    _exact(p, end)
    return Channel(cid, sid, topic, encoding, meta)


def parse_message(buf: bytes | memoryview, pos: int, end: int) -> Message:
    if pos + 22 > end:
        raise _Bad("short message")
    cid, seq, log_time, publish_time = _MESSAGE.unpack_from(buf, pos)
    return Message(cid, seq, log_time, publish_time, bytes(buf[pos + 22 : end]))


def _metadata(buf: memoryview, pos: int, end: int) -> Metadata:
    name, p = _str(buf, pos, end)
    meta, p = _map(buf, p, end)
    _exact(p, end)
    return Metadata(name, meta)


def _attachment(buf: memoryview, pos: int, end: int) -> Attachment:
    if pos + 16 > end:
        raise _Bad("short attachment")
    log_time, create_time = _U64.unpack_from(buf, pos)[0], _U64.unpack_from(buf, pos + 8)[0]
    name, p = _str(buf, pos + 16, end)
    media, p = _str(buf, p, end)
    if p + 8 > end:
        raise _Bad("short attachment")
    (n,) = _U64.unpack_from(buf, p)
    if p + 8 + n + 4 != end:
        raise _Bad("attachment length disagrees with its fields")
    data = bytes(buf[p + 8 : p + 8 + n])
    (crc,) = _U32.unpack_from(buf, p + 8 + n)
    if crc and zlib.crc32(buf[pos : p + 8 + n]) != crc:
        raise _Bad("attachment CRC mismatch")
    return Attachment(log_time, create_time, name, media, data)


def _decompressed(buf: memoryview, pos: int, end: int, budget: InflationBudget) -> bytes:
    """The decompressed, CRC-checked records of the chunk whose content is buf[pos:end]
    (its declared size charged to `budget` first)."""
    if pos + _CHUNK_HEAD.size + 4 > end:
        raise _Bad("short chunk")
    _, _, size, crc = _CHUNK_HEAD.unpack_from(buf, pos)
    compression, p = _str(buf, pos + _CHUNK_HEAD.size, end)
    if compression not in _COMPRESSIONS:
        raise _Bad(f"unknown chunk compression {compression[:20]!r}")
    if p + 8 > end:
        raise _Bad("short chunk")
    (n,) = _U64.unpack_from(buf, p)
    _exact(p + 8 + n, end)
    if size > MAX_CHUNK_BYTES:
        raise _Bad("implausible chunk size")
    budget.charge(size, pos - 9)
    try:
        data = inflate(compression, buf[p + 8 : end], size)
    except InflateError as exc:
        raise _Bad(str(exc)) from None
    if crc and zlib.crc32(data) != crc:
        raise _Bad("chunk CRC mismatch")
    return data


def _tiling(data: bytes) -> tuple[list[int], list[tuple[int, int]]]:
    """Walk a decompressed chunk's records, which must tile it exactly: (offset of each
    message record, (start, end) of each schema or channel record); raise _Bad otherwise."""
    q, stop = 0, len(data)
    messages: list[int] = []
    others: list[tuple[int, int]] = []
    unpack = _RECORD.unpack_from
    while q < stop:
        if q + 9 > stop:
            raise _Bad("chunk records overrun")
        op, length = unpack(data, q)
        if op not in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE) or q + 9 + length > stop:
            raise _Bad("chunk records overrun")
        if op == OP_MESSAGE:
            messages.append(q)
        else:
            others.append((q, q + 9 + length))
        q += 9 + length
    return messages, others


def chunk_records(buf: memoryview, pos: int, end: int, budget: InflationBudget) -> bytes:
    """The decompressed, CRC-checked records of the chunk whose content is buf[pos:end]."""
    data = _decompressed(buf, pos, end, budget)
    # the records inside must tile the chunk exactly (as _tiling, without collecting them)
    q, stop = 0, len(data)
    while q < stop:
        if q + 9 > stop:
            raise _Bad("chunk records overrun")
        op, length = _RECORD.unpack_from(data, q)
        if op not in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE) or q + 9 + length > stop:
            raise _Bad("chunk records overrun")
        q += 9 + length
    return data


@dataclass(frozen=True)
class IndexedChunk:
    """A decompressed, CRC-checked chunk and where its message records are, as arrays in
    offset (file) order: each message's payload start and length in `data`, channel id and
    log time; `others` the (start, end) of its schema and channel records."""

    data: bytes
    starts: Any  # int64 payload offsets in `data` (past the 31-byte record and message header)
    lengths: Any  # int64 payload lengths, bytes
    channels: Any  # uint16 channel ids
    log_times: Any  # uint64 ns
    others: list[tuple[int, int]]

    def definitions(self) -> Iterator[Schema | Channel]:
        """The chunk's schema and channel records (a malformed one skipped, as in iter_chunk)."""
        for a, b in self.others:
            try:
                if self.data[a] == OP_CHANNEL:
                    yield parse_channel(self.data, a + 9, b)
                elif self.data[a] == OP_SCHEMA:
                    yield parse_schema(self.data, a + 9, b)
            except _Bad:
                continue


# a Message record's opcode, length and header: 31 bytes, packed
_MESSAGE_HEAD = [("op", "u1"), ("length", "<u8"), ("channel", "<u2"), ("sequence", "<u4")]
_MESSAGE_HEAD += [("log_time", "<u8"), ("publish_time", "<u8")]


def _heads(data: bytes, offsets: Any) -> Any:
    """The 31-byte headers of the message records at `offsets` (int64, each <= len - 31)."""
    import numpy as np

    head = np.dtype(_MESSAGE_HEAD)
    if len(data) < head.itemsize:
        return np.zeros(0, head)
    # every 31-byte window of the chunk as one item (a view: no copy), then the records' ones
    # (gathered as plain bytes, which numpy copies item by item much faster than fields)
    raw = np.dtype((np.void, head.itemsize))
    windows = np.ndarray((len(data) - head.itemsize + 1,), raw, data, strides=(1,))
    return windows[offsets].view(head)


def _following_indices(buf: memoryview, pos: int, stop: int) -> Any:
    """The Message Index records that follow a chunk ending at `pos` (the writer puts one per
    channel right after its chunk), as (record offsets, log times, channel ids) arrays; None
    when there are none, or a channel repeats. Stops at the first other or malformed record."""
    import numpy as np

    cids: list[int] = []
    counts: list[int] = []
    spans: list[bytes] = []
    while pos + 15 <= stop:
        op, length = _RECORD.unpack_from(buf, pos)
        body, end = pos + 9, pos + 9 + length
        if op != OP_MESSAGE_INDEX or end > stop:
            break
        (cid,), (n,) = _U16.unpack_from(buf, body), _U32.unpack_from(buf, body + 2)
        if n % 16 or body + 6 + n != end:
            break
        cids.append(cid)
        counts.append(n // 16)
        spans.append(buf[body + 6 : end])
        pos = end
    if not cids or len(set(cids)) != len(cids):
        return None
    pairs = np.frombuffer(b"".join(spans), "<u8").reshape(-1, 2)
    return pairs[:, 1], pairs[:, 0], np.repeat(np.asarray(cids, np.uint16), counts)


def _by_index(data: bytes, indices: Any) -> IndexedChunk | None:
    """The chunk's message records located from its message indices (record offsets, log
    times, channel ids), vectorised: every indexed offset must hold a message record of that
    channel and log time, the records must not overlap, and what lies between them must be
    schema and channel records only (so no message was left out of the index). None when any
    of that fails: walk the chunk instead."""
    import numpy as np

    size = len(data)
    if indices is None or not len(indices[0]) or size < 31:
        return None
    offsets, times, cids = indices
    if int(offsets.max()) > size - 31:
        return None
    order = np.argsort(offsets, kind="stable")
    offsets, times, cids = offsets[order].astype(np.int64), times[order], cids[order]
    head = _heads(data, offsets)
    length = head["length"]
    if (
        not (head["op"] == OP_MESSAGE).all()
        or not (head["channel"] == cids).all()
        or not (head["log_time"] == times).all()
        or not ((length >= 22) & (length <= size)).all()
    ):
        return None
    ends = offsets + 9 + length.astype(np.int64)
    before = np.concatenate(([0], ends))
    gaps = np.append(offsets, size) - before  # the bytes before each record, and after the last
    if (gaps < 0).any():
        return None
    others: list[tuple[int, int]] = []
    for k in np.flatnonzero(gaps).tolist():
        a = int(before[k])
        try:
            found, between = _tiling(data[a : a + int(gaps[k])])
        except _Bad:
            return None
        if found:
            return None  # a message the index does not name
        others += [(a + s, a + e) for s, e in between]
    return IndexedChunk(data, offsets + 31, length.astype(np.int64) - 22, cids, times, others)


def indexed_chunk(data: bytes, indices: Any = None) -> IndexedChunk:
    """A decompressed chunk with its message records located: from its message indices when
    they agree with it (vectorised), else by walking its records (_Bad if they do not tile)."""
    import numpy as np

    found = _by_index(data, indices)
    if found is not None:
        return found
    messages, others = _tiling(data)
    offsets = np.asarray(messages, np.int64)
    offsets = offsets[offsets <= len(data) - 31]
    head = _heads(data, offsets)
    keep = head["length"] >= 22  # a malformed short message is skipped, as iter_chunk does
    return IndexedChunk(
        data,
        offsets[keep] + 31,
        head["length"][keep].astype(np.int64) - 22,
        head["channel"][keep],
        head["log_time"][keep],
        others,
    )


def iter_chunk(data: bytes) -> Iterator[Schema | Channel | Message]:
    """The schema, channel and message records of a decompressed chunk."""
    q, stop = 0, len(data)
    while q < stop:
        op, length = _RECORD.unpack_from(data, q)
        body, q = q + 9, q + 9 + length
        try:
            if op == OP_MESSAGE:
                yield parse_message(data, body, q)
            elif op == OP_CHANNEL:
                yield parse_channel(data, body, q)
            elif op == OP_SCHEMA:
                yield parse_schema(data, body, q)
        except _Bad:  # CRC-checked, so only a foreign writer's malformed record lands here
            continue


def _structure(op: int, buf: memoryview, pos: int, end: int, budget: InflationBudget) -> object:
    """Check (and parse, where useful) one top-level record's content; raise _Bad."""
    if op == OP_CHUNK:
        return chunk_records(buf, pos, end, budget)
    if op == OP_SCHEMA:
        return parse_schema(buf, pos, end)
    if op == OP_CHANNEL:
        return parse_channel(buf, pos, end)
    if op == OP_MESSAGE:
        return parse_message(buf, pos, end)
    if op == OP_METADATA:
        return _metadata(buf, pos, end)
    if op == OP_ATTACHMENT:
        return _attachment(buf, pos, end)
    if op == OP_HEADER:
        profile, p = _str(buf, pos, end)
        library, p = _str(buf, p, end)
        _exact(p, end)
        return (profile, library)
    if op == OP_MESSAGE_INDEX:
        if pos + 6 > end:
            raise _Bad("short message index")
        (n,) = _U32.unpack_from(buf, pos + 2)
        if n % 16 or pos + 6 + n != end:
            raise _Bad("message index length disagrees")
        return None
    if op == OP_DATA_END:
        _exact(pos + 4, end)
        return None
    if op == OP_FOOTER:
        _exact(pos + 20, end)
        return None
    return None  # summary-section records: only their framing is checked


def _resync(buf: memoryview, start: int, stop: int, budget: InflationBudget) -> int | None:
    """The offset of the next intact chunk or attachment at or after `start`, or None."""
    raw = buf.obj if isinstance(buf.obj, (bytes, mmap.mmap)) else bytes(buf)
    best: int | None = None
    for op in (OP_CHUNK, OP_ATTACHMENT):
        pos = start
        while best is None or pos < best:
            pos = raw.find(bytes((op,)), pos, stop)
            if pos < 0 or pos + 9 > stop:
                break
            (length,) = _U64.unpack_from(buf, pos + 1)
            end = pos + 9 + length
            if end <= stop and _plausible(op, buf, pos + 9, end):
                try:
                    _structure(op, buf, pos + 9, end, budget)
                except _Bad:
                    pass
                else:
                    best = pos if best is None else min(best, pos)
                    break
            pos += 1
    return best


def _plausible(op: int, buf: memoryview, pos: int, end: int) -> bool:
    """Cheap checks before a candidate record is decompressed or CRC-checked."""
    if op == OP_CHUNK:
        if pos + 36 > end:
            return False
        (clen,) = _U32.unpack_from(buf, pos + 28)
        return clen <= 4 and pos + 32 + clen + 8 <= end
    if pos + 24 > end:
        return False
    (nlen,) = _U32.unpack_from(buf, pos + 16)
    return nlen < 4096 and pos + 20 + nlen <= end


def _summary(buf: memoryview, n: int, report: ScanReport) -> tuple[int, list[object]]:
    """(where the summary starts, its schema and channel records) when the footer and the
    summary CRC hold; (n, []) otherwise."""
    footer = n - len(MAGIC) - 9 - 20
    if footer < len(MAGIC) or bytes(buf[n - len(MAGIC) : n]) != MAGIC:
        return n, []
    op, length = _RECORD.unpack_from(buf, footer)
    if op != OP_FOOTER or length != 20:
        return n, []
    start, _, crc = struct.unpack_from("<QQI", buf, footer + 9)
    if start == 0 or not len(MAGIC) <= start <= footer:
        return n, []
    if crc and zlib.crc32(buf[start : footer + 9 + 16]) != crc:
        return n, []
    found: list[object] = []
    pos = start
    try:
        while pos < footer:
            op, length = _RECORD.unpack_from(buf, pos)
            body, end = pos + 9, pos + 9 + length
            if end > footer:
                return n, []
            if op == OP_SCHEMA:
                found.append(parse_schema(buf, body, end))
            elif op == OP_CHANNEL:
                found.append(parse_channel(buf, body, end))
            elif op == OP_STATISTICS:
                (count,) = _U64.unpack_from(buf, body)
                report.summary_messages = count
                p = body + 42  # past the counts and the time span
                (mlen,) = _U32.unpack_from(buf, p)
                q = p + 4
                while q < p + 4 + mlen:
                    cid, cnt = _U16.unpack_from(buf, q)[0], _U64.unpack_from(buf, q + 2)[0]
                    report.summary_channel_counts[cid] = cnt
                    q += 10
            pos = end
    except (_Bad, struct.error):
        return n, []
    report.finalized = True
    return start, found


def _open(path: Path) -> tuple[memoryview, object]:
    with open(path, "rb") as f:
        head = f.read(len(MAGIC))
        if head != MAGIC:
            raise NotMcapError(f"{path}: not an MCAP log")
        mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    return memoryview(mm), mm


def scan(
    path: str | Path, report: ScanReport | None = None, *, indexed: bool = False
) -> Iterator[object]:
    """Every intact record of an MCAP file in file order, then nothing more; damage goes to
    `report`. Yields Schema/Channel/Message/Metadata/Attachment objects and, for each intact
    chunk, its decompressed records as `bytes` (walk them with `iter_chunk`), or, if
    `indexed`, as an `IndexedChunk` (its message records located with the chunk's message
    indices, vectorised). Schemas and channels of an intact summary come first (they name
    channels whose chunk was lost). Raises NotMcapError for a file that is not MCAP at all."""
    report = report if report is not None else ScanReport()
    buf, mm = _open(Path(path))
    try:
        n = len(buf)
        report.size = n
        budget = InflationBudget(n, path)
        data_end, defs = _summary(buf, n, report)
        _header(buf, data_end, report)  # known before the first record is yielded
        yield from defs
        pos = len(MAGIC)
        damaged_from: int | None = None
        why = ""
        while pos < data_end:
            if pos + 9 <= data_end:
                op, length = _RECORD.unpack_from(buf, pos)
                end = pos + 9 + length
            else:
                op, end = -1, data_end + 1
            try:
                item = _item(op, buf, pos, end, data_end, indexed, budget)
            except (_Bad, struct.error) as exc:
                if damaged_from is None:
                    damaged_from, why = pos, str(exc)
                nxt = _resync(buf, pos + 1, data_end, budget)
                if nxt is None:
                    _damage(report, damaged_from, data_end, why, tail=True)
                    break
                _damage(report, damaged_from, nxt, why, tail=False)
                damaged_from, pos = None, nxt
                continue
            pos = end
            if op == OP_HEADER:
                report.profile, report.library = item  # type: ignore[misc]
            elif op in (OP_DATA_END, OP_FOOTER):
                break
            elif item is not None:
                yield item
    finally:
        try:
            buf.release()
            mm.close()  # type: ignore[attr-defined]
        except BufferError:  # a slice still alive: the mapping goes with the last reference
            pass


def _item(
    op: int,
    buf: memoryview,
    pos: int,
    end: int,
    data_end: int,
    indexed: bool,
    budget: InflationBudget,
) -> object:
    """The checked record at buf[pos:end] (an IndexedChunk for a chunk of an indexed scan)."""
    if op not in _KNOWN:
        raise _Bad("unknown record")
    if end > data_end:
        raise _Bad("record runs past the end of the file")
    if indexed and op == OP_CHUNK:
        indices = _following_indices(buf, end, data_end)
        return indexed_chunk(_decompressed(buf, pos + 9, end, budget), indices)
    return _structure(op, buf, pos + 9, end, budget)


def _header(buf: memoryview, stop: int, report: ScanReport) -> None:
    pos = len(MAGIC)
    try:
        op, length = _RECORD.unpack_from(buf, pos)
        if op == OP_HEADER and pos + 9 + length <= stop:
            no_chunk = InflationBudget(0)  # a header record inflates nothing
            report.profile, report.library = _structure(
                op, buf, pos + 9, pos + 9 + length, no_chunk
            )
    except (_Bad, struct.error):
        pass


def _damage(report: ScanReport, start: int, stop: int, why: str, *, tail: bool) -> None:
    report.dropped_bytes += stop - start
    if tail and why == "record runs past the end of the file":
        report.damage.append(f"cut short: the last {stop - start} bytes are an incomplete record")
    else:
        report.damage.append(f"bytes {start}-{stop} damaged ({why}), skipped")


def is_finalized(path: str | Path) -> bool:
    """Whether the file is a whole MCAP file: its magic, and at its end a footer record then
    the magic again (what a writer's finish leaves; a cut-short file lacks them)."""
    tail = len(MAGIC) + 9 + 20  # footer record (opcode, length, 20 bytes), then the magic
    try:
        with open(path, "rb") as f:
            if f.read(len(MAGIC)) != MAGIC:
                return False
            f.seek(0, 2)
            if f.tell() < len(MAGIC) + tail:
                return False
            f.seek(-tail, 2)
            end = f.read(tail)
    except OSError:
        return False
    op, length = _RECORD.unpack_from(end, 0)
    return op == OP_FOOTER and length == 20 and end[-len(MAGIC) :] == MAGIC


def is_mcap(path: str | Path) -> bool:
    """Whether the file starts with the MCAP magic."""
    try:
        with open(path, "rb") as f:
            return f.read(len(MAGIC)) == MAGIC
    except OSError:
        return False
