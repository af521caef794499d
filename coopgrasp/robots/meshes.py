"""Mesh files for consumers that read only some formats (Rerun: STL, OBJ, GLB/GLTF; MuJoCo:
STL, OBJ, MSH; neither Collada, which many public descriptions use).

Collada (.dae) is converted to a binary STL in metres by trimesh (through pycollada), cached in
the user's cache directory keyed on the source's content, so each mesh is converted once. The
same module and names as the MuJoCo backend's converter (`cache_dir`, `convert_to_stl`,
`mesh_for_mujoco`), plus `mesh_for_rerun`.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

from coopgrasp.core.errors import BuildError

#: what MuJoCo's compiler reads itself
MUJOCO_FORMATS = frozenset({".stl", ".obj", ".msh"})
#: what Rerun's Asset3D reads itself, and its media type
RERUN_FORMATS = {
    ".stl": "model/stl",
    ".obj": "model/obj",
    ".glb": "model/gltf-binary",
    ".gltf": "model/gltf+json",
}
#: what is converted first
CONVERTIBLE = frozenset({".dae"})


def cache_dir() -> Path:
    """Where converted meshes are kept ($COOPGRASP_CACHE, else $XDG_CACHE_HOME/coopgrasp)."""
    root = os.environ.get("COOPGRASP_CACHE")
    if root:
        return Path(root)
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "coopgrasp"


def _readable(path: Path, formats: frozenset[str] | set[str], who: str, where) -> Path:
    suffix = path.suffix.lower()
    if not path.is_file():
        raise BuildError(where, f"mesh file not found: {path}")
    if suffix in formats:
        return path
    if suffix in CONVERTIBLE:
        return convert_to_stl(path, where)
    readable = ", ".join(sorted(set(formats) | CONVERTIBLE))
    raise BuildError(
        where,
        f"{who} cannot read the mesh {path} ({suffix or 'no extension'}); "
        f"convert it to one of: {readable}",
    )


def mesh_for_mujoco(path: Path, where: tuple[str | int, ...] = ()) -> Path:
    """A mesh file MuJoCo reads for `path` (converted and cached if needed)."""
    return _readable(path, MUJOCO_FORMATS, "MuJoCo", where)


def mesh_for_rerun(path: Path, where: tuple[str | int, ...] = ()) -> Path:
    """A mesh file Rerun's Asset3D reads for `path` (converted and cached if needed)."""
    return _readable(path, set(RERUN_FORMATS), "Rerun", where)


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


def visual_meshes(urdf_text: str) -> list[Path]:
    """The distinct mesh files a URDF's <visual> elements name (absolute paths)."""
    import xml.etree.ElementTree as ET

    out: list[Path] = []
    for mesh in ET.fromstring(urdf_text).iterfind("link/visual/geometry/mesh"):
        path = Path(mesh.get("filename", ""))
        if path.is_absolute() and path not in out:
            out.append(path)
    return out


def mesh_attachments(urdf_text: str, where: tuple[str | int, ...] = ()) -> dict[str, bytes]:
    """The log attachments of a robot's visual meshes, in formats Rerun reads: one
    `meshes/<content hash><suffix>` per file, and `meshes/index/<source path>` naming it."""
    out: dict[str, bytes] = {}
    for path in visual_meshes(urdf_text):
        readable = mesh_for_rerun(path, where)
        data = readable.read_bytes()
        name = f"meshes/{hashlib.sha256(data).hexdigest()[:16]}{readable.suffix.lower()}"
        out[name] = data
        out[f"meshes/index/{path}"] = name.encode()
    return out
