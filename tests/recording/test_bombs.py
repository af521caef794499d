"""Decompression bombs: every reader inflates a chunk only up to the size it declares, and a
file only up to `INFLATION_RATIO` times its size; a bomb is a one-line error, exit 2.

The files are crafted with the mcap library's own record classes (a Chunk record whose
declared size, compression and content the test chooses), so they are well-formed MCAP in
every respect but the one under test."""

from __future__ import annotations

import os
import subprocess
import sys
import tracemalloc
import zlib
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import lz4.frame
import pytest
import zstandard
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.data_stream import RecordBuilder
from mcap.records import Channel, Chunk, DataEnd, Footer, Header, Message, Schema

from coopgrasp.recording import scan as scan_module
from coopgrasp.recording.fastread import read_messages
from coopgrasp.recording.scan import (
    MAGIC,
    DecompressionBombError,
    InflationBudget,
    ScanReport,
    scan,
)
from coopgrasp.recording.tools import log_info, recover
from tests.conftest import ROOT

CLI = [sys.executable, "-m", "coopgrasp.cli"]
HANG_GUARD_S = 180  # a hang guard only
PAYLOAD = 1000  # bytes of each crafted message (zeros: they compress to almost nothing)


def _record(rec: object) -> bytes:
    b = RecordBuilder()
    rec.write(b)  # type: ignore[attr-defined]
    return b.end()


@lru_cache(maxsize=4)
def _content(n_bytes: int, *, defs: bool) -> bytes:
    """Chunk content of about n_bytes: (a schema and a channel, then) message records."""
    head = b""
    if defs:
        head = _record(Schema(1, b"string data\n", "ros2msg", "std_msgs/msg/String"))
        head += _record(Channel(1, "/bomb", "cdr", {}, 1))
    msg = _record(Message(1, 1, bytes(PAYLOAD), 1, 0))
    return head + msg * max(0, (n_bytes - len(head)) // len(msg))


@dataclass(frozen=True)
class Piece:
    """One crafted chunk: its content is `actual` bytes; it declares `declared` of them."""

    compression: str  # 'zstd', 'lz4' or '' (none)
    actual: int
    declared: int | None = None  # None: the truth
    stated: bool = True  # zstd's and lz4's frames state their content size

    @property
    def says(self) -> int:
        return len(self.content) if self.declared is None else self.declared

    @property
    def content(self) -> bytes:
        return _content(self.actual, defs=True)

    @property
    def honest(self) -> bool:
        return self.declared is None or self.declared == len(self.content)


def _compress(compression: str, data: bytes, stated: bool) -> bytes:
    if compression == "zstd":
        return zstandard.ZstdCompressor(write_content_size=stated).compress(data)
    if compression == "lz4":
        return lz4.frame.compress(data, store_size=stated)
    return data


def craft(path: Path, pieces: list[Piece]) -> Path:
    """An MCAP file (header, the chunks, data end, an empty footer) with these chunks."""
    out = bytearray(MAGIC) + _record(Header("ros2", "bomb-test"))
    for k, piece in enumerate(pieces):
        content = piece.content
        raw = _compress(piece.compression, content, piece.stated)
        crc = zlib.crc32(content) if piece.honest else 0
        out += _record(Chunk(piece.compression, raw, k + 1, k + 1, crc, piece.says))
    out += _record(DataEnd(0)) + _record(Footer(0, 0, 0)) + MAGIC
    path.write_bytes(bytes(out))
    return path


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [*CLI, *args], capture_output=True, text=True, timeout=HANG_GUARD_S, env=env
    )


# --- the command line: a bomb is a one-line error, exit 2 -----------------------------------


def test_log_info_and_recover_refuse_a_bomb_at_once(tmp_path) -> None:
    """In this process (the quick suite's case): exit 2, one line, no copy left behind."""
    from typer.testing import CliRunner

    from coopgrasp.cli import app

    bomb = craft(tmp_path / "bomb.mcap", [Piece("zstd", 64 << 20)])
    copy = tmp_path / "copy.mcap"
    for args in (["log", "info", str(bomb)], ["log", "recover", str(bomb), str(copy)]):
        result = CliRunner().invoke(app, args)
        assert result.exit_code == 2, result.output
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and "refused as a decompression bomb" in lines[0], lines
    assert not copy.exists()


@pytest.mark.slow
@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_every_tool_refuses_a_bomb_with_one_line_exit_2(tmp_path, compression) -> None:
    """A few-KB (zstd) / 260 KB (lz4) file with an honest chunk declaring 64 MiB (the
    outsider's 22 KB file declared 256 MiB: `log info` took 20 s)."""
    bomb = craft(tmp_path / "bomb.mcap", [Piece(compression, 64 << 20)])
    assert bomb.stat().st_size * scan_module.INFLATION_RATIO < 64 << 20
    recovered = tmp_path / "out.mcap"
    for args in (
        ["log", "info", str(bomb)],
        ["replay", str(bomb), "--save", str(tmp_path / "out.rrd")],
        ["report", str(bomb), "--out", str(tmp_path / "report")],
        ["log", "recover", str(bomb), str(recovered)],
    ):
        res = _cli(*args)
        what = " ".join(args[:2]) + ": " + res.stderr
        assert res.returncode == 2, what
        assert "Traceback" not in res.stderr, what
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: "), what
        assert "decompression bomb" in lines[0] and str(bomb) in lines[0], what
    assert not recovered.exists()  # no partial copy left behind
    assert not (tmp_path / "out.rrd").exists()


# --- the scan itself, over the space of crafted files ---------------------------------------

SMALL_FLOOR = 256 * 1024  # the floor while the property runs, so small files can be bombs

pieces = st.builds(
    Piece,
    compression=st.sampled_from(["zstd", "lz4", ""]),
    actual=st.integers(0, 3 << 20),
    declared=st.one_of(st.none(), st.integers(0, 3 << 20)),
    stated=st.booleans(),
)


def _inflate_all(path: Path, indexed: bool) -> tuple[ScanReport, list[int], int, Exception | None]:
    """Scan the whole file, keeping nothing: (report, each chunk's size, peak traced bytes,
    the error it ended with)."""
    report, sizes, error = ScanReport(), [], None
    tracemalloc.start()
    try:
        for item in scan(path, report, indexed=indexed):
            data = getattr(item, "data", item)
            if isinstance(data, bytes):
                sizes.append(len(data))
            del item, data
    except DecompressionBombError as exc:
        error = exc
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    return report, sizes, peak, error


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,  # the same 40 files on every machine: CI sees what the suite saw
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(chunks=st.lists(pieces, min_size=1, max_size=4), indexed=st.booleans())
def test_no_read_inflates_past_what_chunks_declare_or_the_files_bound(
    tmp_path, monkeypatch, chunks, indexed
) -> None:
    """Whatever the chunks declare and hold: a chunk is inflated at most to its declared size
    (memory never holds much more than the largest declared chunk), a chunk lying about its
    size is damage (its bytes never come out), the declared total beyond the bound is a
    DecompressionBombError raised before that chunk is inflated, and a file within the bound
    reads every honest chunk whole."""
    monkeypatch.setattr(scan_module, "INFLATION_FLOOR_BYTES", SMALL_FLOOR)
    path = craft(tmp_path / "crafted.mcap", chunks)
    limit = InflationBudget(path.stat().st_size).limit
    report, sizes, peak, error = _inflate_all(path, indexed)
    largest = max(p.says for p in chunks)
    # at most a few copies of the largest declared chunk (the chunk as read, its inflated
    # bytes, a record sliced out of them), never what a lying chunk would inflate to
    assert peak <= 3 * largest + (1 << 20), (peak, largest)
    honest = [len(p.content) for p in chunks if p.honest]
    total = sum(p.says for p in chunks)
    assert (error is not None) == (total > limit), (total, limit, error)
    if error is None:
        assert sizes == honest  # every honest chunk whole, nothing of a lying one
        assert bool(report.damage) == (len(honest) < len(chunks)), report.damage
    else:
        assert "decompression bomb" in str(error)
        assert sizes == honest[: len(sizes)]


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_a_chunk_declaring_1000_bytes_is_never_inflated_further(tmp_path, compression) -> None:
    """The outsider's case: a chunk declaring 1000 bytes that holds far more (here 64 MiB;
    their lz4 chunk of 4.3 MB peaked at 2.09 GB): every reader skips it as damage within a
    few MiB of memory, and reads the honest chunk after it."""
    liar, honest = Piece(compression, 64 << 20, declared=1000), Piece("zstd", 50_000)
    path = craft(tmp_path / "liar.mcap", [liar, honest])
    per_message = len(_record(Message(1, 1, bytes(PAYLOAD), 1, 0)))
    expected = (len(honest.content) - len(_content(0, defs=True))) // per_message
    reads = {
        "log info": lambda: log_info(path).topics["/bomb"][1],
        "read_messages": lambda: read_messages(path).count("/bomb"),
        "recover": lambda: recover(path, tmp_path / "copy.mcap").topics["/bomb"][1],
    }
    for what, read in reads.items():
        tracemalloc.start()
        try:
            got = read()
        finally:
            peak = tracemalloc.get_traced_memory()[1]
            tracemalloc.stop()
        assert peak < 8 << 20, (what, peak)
        assert got == expected, what
    assert log_info(path).damage  # the lying chunk is said to be damaged
    assert not read_messages(path).complete
