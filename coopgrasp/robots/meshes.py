"""Mesh files for engines that read only some formats (MuJoCo: STL, OBJ, MSH; not Collada).

`mesh_for_mujoco(path)` returns a file MuJoCo can load: the mesh itself, or for Collada (.dae)
a converted binary STL, cached beside the user's cache directory and keyed on the source's
content, so a scene is converted once. A format nothing here reads is a located error naming
the file.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from coopgrasp.core.errors import BuildError

#: what MuJoCo's compiler reads itself
MUJOCO_FORMATS = frozenset({".stl", ".obj", ".msh"})
#: what is converted first
CONVERTIBLE = frozenset({".dae"})


def cache_dir() -> Path:
    """Where converted meshes are kept ($COOPGRASP_CACHE, else $XDG_CACHE_HOME/coopgrasp)."""
    root = os.environ.get("COOPGRASP_CACHE")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "coopgrasp"


def mesh_for_mujoco(path: Path, where: tuple[str | int, ...] = ()) -> Path:
    """A mesh file MuJoCo reads for `path` (converted and cached if needed); `where` locates
    the URDF that names it, for the error."""
    suffix = path.suffix.lower()
    if not path.is_file():
        raise BuildError(where, f"mesh file not found: {path}")
    if suffix in MUJOCO_FORMATS:
        return path
    if suffix in CONVERTIBLE:
        return convert_to_stl(path, where)
    readable = ", ".join(sorted(MUJOCO_FORMATS | CONVERTIBLE))
    raise BuildError(
        where,
        f"MuJoCo cannot read the mesh {path} ({suffix or 'no extension'}); "
        f"convert it to one of: {readable}",
    )


def convert_to_stl(path: Path, where: tuple[str | int, ...] = ()) -> Path:
    """Collada (or any trimesh-readable mesh) -> a cached binary STL in metres (the Collada
    `<unit>` applied), its axes as written (as ROS viewers draw a URDF's meshes)."""
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    out = cache_dir() / "meshes" / f"{path.stem}-{digest}.stl"
    if out.is_file():
        return out
    import trimesh  # reads Collada through pycollada

    try:
        loaded = trimesh.load(str(path), force="mesh")
    except Exception as exc:  # trimesh and pycollada raise many kinds for a broken file
        raise BuildError(where, f"cannot convert the mesh {path}: {exc}") from None
    if loaded.is_empty:
        raise BuildError(where, f"the mesh {path} holds no triangles")
    if loaded.units and loaded.units != "meters":  # Collada's <unit meter=...>; URDF is in m
        loaded.convert_units("meters")
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(f".{os.getpid()}.tmp")
    loaded.export(str(tmp), file_type="stl")
    os.replace(tmp, out)  # atomic: parallel sweep workers never read half a file
    return out
