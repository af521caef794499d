"""Damaged logs: the CRC-checked scan keeps every intact record and nothing corrupt.

The reference is the official `mcap` reader on the undamaged original: its chunk index says
which byte ranges hold which messages, so a chunk untouched by the damage must come back whole
from `log recover`, and nothing may come back that the original did not hold."""

from __future__ import annotations

import io
import os
import random
import struct
import subprocess
import sys
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap.stream_reader import StreamReader

from coopgrasp.recording.reader import read_log
from coopgrasp.recording.scan import NotMcapError, ScanReport, scan
from coopgrasp.recording.tools import log_info, recover
from tests.conftest import ROOT

IDEAL = str(ROOT / "experiments" / "ideal_grasp.yaml")
CLI = [sys.executable, "-m", "coopgrasp.cli"]
HANG_GUARD_S = 180  # a hang guard only


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run(
        [*CLI, *args], capture_output=True, text=True, timeout=HANG_GUARD_S, env=env, cwd=cwd
    )


class Original:
    """A real log and what the official reader says about it."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.data = path.read_bytes()
        summary = make_reader(io.BytesIO(self.data)).get_summary()
        self.topics = {c.id: c.topic for c in summary.channels.values()}
        self.messages = Counter(official_messages(self.data))
        (self.summary_start,) = struct.unpack_from("<Q", self.data, len(self.data) - 8 - 20)
        self.chunks = []  # (start, end, [(topic, t, data)], {channel ids defined}, [channel ids])
        for ci in summary.chunk_indexes:
            a, b = ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length
            records = _records(self.data[a:b])
            msgs = [r for r in records if type(r).__name__ == "Message"]
            self.chunks.append(
                (
                    a,
                    b,
                    [(self.topics[m.channel_id], m.log_time, bytes(m.data)) for m in msgs],
                    {r.id for r in records if type(r).__name__ == "Channel"},
                    [m.channel_id for m in msgs],
                )
            )

    def expected(self, flips: list[int], cut: int | None) -> Counter:
        """Messages that must survive: those of every chunk untouched by the damage whose
        channel is defined in an untouched chunk or in an untouched summary."""
        end = len(self.data) if cut is None else cut
        summary_ok = cut is None and all(f < self.summary_start for f in flips)
        intact = [
            c for c in self.chunks if c[1] <= end and not any(c[0] <= f < c[1] for f in flips)
        ]
        defined = set().union(*(c[3] for c in intact)) if intact else set()
        out: Counter = Counter()
        for _, _, msgs, _, cids in intact:
            for m, cid in zip(msgs, cids, strict=True):
                if summary_ok or cid in defined:
                    out[m] += 1
        return out


def _records(blob: bytes) -> list:
    out = []
    try:
        for r in StreamReader(io.BytesIO(blob), skip_magic=True).records:
            out.append(r)
    except Exception:  # the end of a slice without a footer
        pass
    return out


def official_messages(blob: bytes) -> list[tuple[str, int, bytes]]:
    """Every message as the official reader reads a finalized file."""
    return [
        (ch.topic, msg.log_time, bytes(msg.data))
        for _, ch, msg in make_reader(io.BytesIO(blob)).iter_messages()
    ]


@pytest.fixture(scope="module")
def original(tmp_path_factory) -> Original:
    path = tmp_path_factory.mktemp("log") / "orig.mcap"
    res = _cli("run", IDEAL, "--duration", "2", "-q", "-o", str(path))
    assert res.returncode == 0, res.stderr
    orig = Original(path)
    assert len(orig.chunks) >= 8  # enough chunks for damage in the middle to matter
    return orig


def _damage(orig: Original, flips: list[tuple[int, int]], cut: int | None, path: Path) -> Path:
    data = bytearray(orig.data)
    for pos, bit in flips:
        data[pos] ^= 1 << bit
    if cut is not None:
        del data[cut:]
    path.write_bytes(bytes(data))
    return path


def _check_recovery(orig: Original, flips: list[int], cut: int | None, src: Path) -> None:
    dst = src.with_name("recovered.mcap")
    info = recover(src, dst)
    got = Counter(official_messages(dst.read_bytes()))  # the official reader reads the copy
    missing = orig.expected(flips, cut) - got
    extra = got - orig.messages
    assert not missing, f"{sum(missing.values())} intact messages lost ({info.dropped})"
    assert not extra, f"{sum(extra.values())} messages the original never held"
    assert info.finalized and info.messages == sum(got.values())
    if flips or cut is not None:
        lost = sum(orig.messages.values()) - info.messages
        assert not lost or info.dropped  # what was lost is said
    # and the other readers take the damaged file without an exception
    log_info(src)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        read_log(src)


def test_an_undamaged_log_is_copied_whole(original, tmp_path) -> None:
    info = recover(original.path, tmp_path / "copy.mcap")
    assert Counter(official_messages((tmp_path / "copy.mcap").read_bytes())) == original.messages
    assert not info.dropped
    assert log_info(original.path).mismatches == [] and not log_info(original.path).damage


def test_a_bad_first_chunk_keeps_every_later_chunk(original, tmp_path) -> None:
    """The old recover stopped at the first bad chunk and dropped all after it."""
    a, b, msgs, *_ = original.chunks[0]
    flip = (a + b) // 2
    src = _damage(original, [(flip, 3)], None, tmp_path / "d.mcap")
    _check_recovery(original, [flip], None, src)
    info = recover(src, tmp_path / "r2.mcap")
    assert info.messages == sum(original.messages.values()) - len(msgs)
    assert any("CRC" in d or "decompress" in d for d in info.dropped), info.dropped


@pytest.mark.parametrize("which", [1, 4, -1])
def test_a_bad_chunk_in_a_cut_short_log_costs_only_that_chunk(original, tmp_path, which) -> None:
    """No summary to lean on: the channels come from the first chunk."""
    a, b, msgs, *_ = original.chunks[which]
    flip = a + 40  # inside the compressed records
    cut = original.chunks[-1][1] - 100  # the last chunk is cut off too
    src = _damage(original, [(flip, 0)], cut, tmp_path / "d.mcap")
    _check_recovery(original, [flip], cut, src)


@pytest.mark.slow
def test_corrupt_times_never_come_out(original, tmp_path) -> None:
    """Flips in the compressed data must not come out as messages at other times (a 4 s log
    once recovered as 811.7 s)."""
    rng = random.Random(7)
    for k in range(6):
        a, b, *_ = original.chunks[rng.randrange(len(original.chunks))]
        flips = [rng.randrange(a + 40, b) for _ in range(3)]
        src = _damage(original, [(f, rng.randrange(8)) for f in flips], None, tmp_path / f"{k}.m")
        info = recover(src, tmp_path / "r.mcap")
        assert info.duration_s <= log_info(original.path).duration_s


def test_log_info_warns_when_the_summary_disagrees(original, tmp_path) -> None:
    a, b, *_ = original.chunks[3]
    src = _damage(original, [((a + b) // 2, 1)], None, tmp_path / "d.mcap")
    info = log_info(src)
    assert info.finalized and info.damage
    # 2 s of ideal_grasp: 2000 ticks x 10 per-tick topics (with /<robot>/contact_true) + 201 /tf
    assert any("the summary counts 20201 messages" in m for m in info.mismatches), info.mismatches
    res = _cli("log", "info", str(src))
    assert res.returncode == 0
    assert "counts disagree" in res.stderr and "Traceback" not in res.stderr
    res = _cli("log", "recover", str(src), str(tmp_path / "r.mcap"))
    assert res.returncode == 0, res.stderr
    assert res.stderr.startswith("dropped: bytes ") and "damaged parts dropped" in res.stdout


def test_a_file_that_is_not_mcap_is_said_so(tmp_path) -> None:
    for name, content in [
        ("empty", b""),
        ("text", b"# README\nhello\n"),
        ("zeros", bytes(4096)),
        ("short", b"\x89MCA"),
    ]:
        path = tmp_path / name
        path.write_bytes(content)
        with pytest.raises(NotMcapError):
            list(scan(path))
        with pytest.raises(NotMcapError):
            log_info(path)


def test_only_the_magic_is_an_empty_unfinalized_log(tmp_path) -> None:
    path = tmp_path / "m.mcap"
    path.write_bytes(b"\x89MCAP0\r\n")
    report = ScanReport()
    assert list(scan(path, report)) == [] and not report.finalized
    assert log_info(path).messages == 0


@settings(
    max_examples=8, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@pytest.mark.slow
@given(seed=st.integers(0, 2**32 - 1))
def test_log_fuzz_quick(original, tmp_path, seed) -> None:
    _fuzz_once(original, tmp_path, seed)


@pytest.mark.slow
@settings(
    max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(seed=st.integers(0, 2**32 - 1))
def test_log_fuzz(original, tmp_path, seed) -> None:
    """Random truncations and byte flips anywhere (header, chunks, indexes, summary, footer)."""
    _fuzz_once(original, tmp_path, seed)


def _fuzz_once(original: Original, tmp_path: Path, seed: int) -> None:
    rng = random.Random(seed)
    n = len(original.data)
    flips = [(rng.randrange(n), rng.randrange(8)) for _ in range(rng.randint(0, 5))]
    flips = [f for f in flips if f[0] >= 8]  # the magic itself: then it is not MCAP at all
    cut = rng.randrange(8, n) if rng.random() < 0.5 else None
    src = _damage(original, flips, cut, tmp_path / "fuzz.mcap")
    _check_recovery(original, [f for f, _ in flips], cut, src)


# --- the command line on damaged and foreign files ------------------------------------------


def _damaged_files(original: Original, folder: Path) -> dict[str, Path]:
    rng = random.Random(3)
    n = len(original.data)
    files = {
        "cut_half": _damage(original, [], n // 2, folder / "cut_half.mcap"),
        "flips": _damage(
            original, [(rng.randrange(8, n), 2) for _ in range(20)], None, folder / "flips.mcap"
        ),
        "header": _damage(original, [(10, 7), (12, 1)], None, folder / "header.mcap"),
        "magic_only": folder / "magic_only.mcap",
        "garbage_after_magic": folder / "garbage.mcap",
        "empty": folder / "empty.mcap",
        "text": ROOT / "README.md",
    }
    files["magic_only"].write_bytes(original.data[:8])
    files["garbage_after_magic"].write_bytes(original.data[:8] + os.urandom(5000))
    files["empty"].write_bytes(b"")
    return files


def _tools(path: Path, folder: Path) -> list[list[str]]:
    return [
        ["log", "info", str(path)],
        ["log", "recover", str(path), str(folder / "out.mcap")],
        ["report", str(path), "--out", str(folder / "report")],
        ["replay", str(path), "--save", str(folder / "out.rrd")],
    ]


def _assert_clean(res: subprocess.CompletedProcess[str], args: list[str]) -> None:
    what = " ".join(args)
    assert "Traceback" not in res.stderr and "Traceback" not in res.stdout, what + res.stderr
    allowed = {0, 2, 1} if args[0] == "report" else {0, 2}
    assert res.returncode in allowed, what + res.stderr
    if res.returncode:  # the error is one line (warnings before it are their own lines)
        errors = [ln for ln in res.stderr.splitlines() if ln.startswith("error")]
        assert len(errors) == 1 and res.stderr.strip().splitlines()[-1] == errors[0], res.stderr


@pytest.mark.parametrize("name", [pytest.param("cut_half", marks=pytest.mark.slow), "text"])
def test_every_tool_on_a_damaged_or_foreign_file_quick(original, tmp_path, name) -> None:
    path = _damaged_files(original, tmp_path)[name]
    for args in _tools(path, tmp_path):
        _assert_clean(_cli(*args), args)


@pytest.mark.slow
def test_every_tool_on_every_damaged_or_foreign_file(original, tmp_path) -> None:
    for name, path in _damaged_files(original, tmp_path).items():
        for args in _tools(path, tmp_path):
            res = _cli(*args)
            _assert_clean(res, args)
            if name in ("empty", "text", "garbage_after_magic") and args[:2] != ["log", "info"]:
                pass
            if name in ("empty", "text"):
                assert res.returncode == 2 and "not an MCAP log" in res.stderr, res.stderr


@pytest.mark.slow
def test_not_mcap_exits_2_for_every_tool(tmp_path) -> None:
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    for args in _tools(empty, tmp_path) + _tools(ROOT / "README.md", tmp_path):
        res = _cli(*args)
        assert res.returncode == 2, res.stderr
        assert res.stderr.strip().endswith("not an MCAP log"), res.stderr
        assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_bad_output_paths_are_one_line_errors(original, tmp_path) -> None:
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    cases = [
        (["log", "recover", str(original.path), str(tmp_path / "missing" / "x.mcap")], 2),
        (["log", "recover", str(original.path), str(tmp_path)], 2),
        (["log", "recover", str(original.path), "/dev/full"], 1),
        (["report", str(original.path), "--out", str(a_file)], 2),
        (["run", IDEAL, "-o", str(tmp_path), "-q", "--duration", "0.1"], 2),
        (["replay", str(original.path), "--save", str(tmp_path)], 2),
        (["replay", str(original.path), "--save", str(tmp_path / "missing" / "x.rrd")], 2),
    ]
    for args, code in cases:
        res = _cli(*args)
        assert res.returncode == code, (args, res.stderr)
        assert "Traceback" not in res.stderr
        assert len(res.stderr.strip().splitlines()) == 1, res.stderr
        assert res.stderr.startswith("error: ")


@pytest.mark.slow
def test_a_log_missing_a_middle_chunk_reads_aligned_and_reports(original, tmp_path) -> None:
    """Every per-tick array holds the same ticks, in order, after a chunk in the middle is lost;
    `report` on it warns and writes its figures (it once ended in an IndexError)."""
    a, b, *_ = original.chunks[len(original.chunks) // 2]
    src = _damage(original, [((a + b) // 2, 5)], (len(original.data) * 3) // 4, tmp_path / "d.mcap")
    with pytest.warns(UserWarning, match="unfinalized or damaged"):
        data = read_log(src)
    whole = read_log(original.path)
    assert 0 < data.count < whole.count
    assert (np.diff(data.t_ns) > 0).all()
    kept = np.isin(whole.t_ns, data.t_ns)
    np.testing.assert_array_equal(data.force, whole.force[kept])
    np.testing.assert_array_equal(data.object, whole.object[kept])
    res = _cli("report", str(src), "--out", str(tmp_path / "rep"))
    assert res.returncode == 0, res.stderr
    assert "warning:" in res.stderr and "Traceback" not in res.stderr
    assert (tmp_path / "rep" / "metrics.json").is_file()
