"""How much disk a log will need, estimated from the experiment before the run starts."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

#: Bytes per control tick on disk, zstd-compressed, measured on the shipped experiments and
#: rounded up (ideal_grasp: 245 B a tick, stable_grasp with pybullet links: 512 B, 2 robots).
_TICK_BYTES = 100
_ROBOT_TICK_BYTES = 300
#: Fixed part: header, metadata, the experiment and URDF attachments, the summary.
_FIXED_BYTES = 1 << 20
#: How much larger a chunk is with a weaker compression than with zstd.
_COMPRESSION_FACTOR = {"zstd": 1.0, "lz4": 2.0, "none": 5.0}


def estimated_log_bytes(experiment: Any) -> int:
    """A generous estimate of the log size (bytes) of a validated experiment."""
    per_tick = _TICK_BYTES + _ROBOT_TICK_BYTES * len(experiment.robots)
    factor = _COMPRESSION_FACTOR.get(experiment.recording.compression, 5.0)
    return int(_FIXED_BYTES + experiment.n_ticks * per_tick * factor)


def free_bytes(path: Path) -> int | None:
    """Free space (bytes, for this user) on the file system that `path` would be written to;
    None when `path` is not a regular file's place (a device such as /dev/null)."""
    path = Path(path)
    if path.exists() and not path.is_file():
        return None
    where = path.parent
    while not where.exists() and where != where.parent:
        where = where.parent
    try:
        return shutil.disk_usage(where).free
    except OSError:
        return None
