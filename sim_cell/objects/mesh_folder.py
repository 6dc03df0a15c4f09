"""A folder of user meshes: every file that can be imported, and why the others were skipped.

`cell eval --objects DIR`, `cell dataset --mesh-dir DIR` and `cell dry-run --object MESH`
all go through here (or `load_mesh_object`), so one broken file never ends a run: it is
skipped with its reason, and the run goes on with the others.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

from sim_cell.errors import ObjectError
from sim_cell.objects.mesh_import import MESH_SUFFIXES, load_mesh_object, read_mesh
from sim_cell.objects.sim_object import SimObject


class SkippedMesh(NamedTuple):
    """A mesh file that was not imported, and why."""

    path: Path
    reason: str


def mesh_files(folder: str | Path) -> list[Path]:
    """The files with a mesh suffix (`MESH_SUFFIXES`) in `folder`, sorted by name.

    Raises `ObjectError` if `folder` is not a folder or holds no mesh file.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise ObjectError(f"mesh folder {str(folder)!r} does not exist or is not a folder")
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in MESH_SUFFIXES)
    if not files:
        raise ObjectError(f"mesh folder {str(folder)!r} holds no mesh files ({', '.join(MESH_SUFFIXES)})")
    return files


def readable_mesh_files(folder: str | Path) -> tuple[list[Path], list[SkippedMesh]]:
    """(files that hold an importable mesh, skipped files with reasons), without building objects.

    A cheap check (read, triangles, finite coordinates) for callers that import the files
    later, e.g. at sizes drawn per object; the repair that follows refuses nothing else.
    """
    readable, skipped = [], []
    for path in mesh_files(folder):
        try:
            read_mesh(path)
        except ObjectError as error:
            skipped.append(SkippedMesh(path, str(error)))
        else:
            readable.append(path)
    return readable, skipped


def load_mesh_folder(
    folder: str | Path, target_size: float, **kwargs: object
) -> tuple[list[SimObject], list[SkippedMesh]]:
    """(objects, skipped files with reasons) for every mesh file in `folder`, scaled to `target_size` [m].

    kwargs go to `load_mesh_object` (density, mass, collision, ...). Each object's
    `repairs` says what was done to it.
    """
    objects, skipped = [], []
    for path in mesh_files(folder):
        try:
            objects.append(load_mesh_object(path, target_size, **kwargs))
        except ObjectError as error:
            skipped.append(SkippedMesh(path, str(error)))
    return objects, skipped
