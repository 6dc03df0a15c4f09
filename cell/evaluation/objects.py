"""The objects of a benchmark run: `--objects` as seeded procedural objects or a folder of meshes."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from cell.errors import EvaluationError
from sim_cell import objects as sim_objects
from sim_cell.objects import SimObject

TEST_SEED_OFFSET = 1_000_000  # procedural test objects use seeds far from training seeds
MESH_SUFFIXES = sim_objects.MESH_SUFFIXES

ObjectFactory = Callable[[], SimObject]
"""Builds one object when called (lazily, one at a time); its `label` names it in records."""


def resolve_objects(spec: str, seed: int = 0, target_size: float = 0.8) -> list[ObjectFactory]:
    """Object factories for an `--objects` value.

    spec: a comma-separated list of families (one seeded object each), a count N (N seeded
    procedural test objects cycling through the families), or a folder of mesh files
    (scaled so that their largest extent is `target_size` [m]).
    """
    spec = str(spec).strip()
    path = Path(spec)
    if spec.isdigit():
        n = int(spec)
        if n < 1:
            raise EvaluationError(f"--objects {spec!r}: need at least one object")
        families = sim_objects.FAMILIES
        return [_factory(families[k % len(families)], TEST_SEED_OFFSET + 1000 * int(seed) + k) for k in range(n)]
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
        if not files:
            raise EvaluationError(f"--objects {spec!r}: the folder holds no mesh files ({', '.join(MESH_SUFFIXES)})")
        files, skipped = sim_objects.readable_mesh_files(path)  # a broken file is skipped, not fatal
        for s in skipped:
            print(f"--objects: skipping {s.path.name}: {s.reason}", file=sys.stderr)
        if not files:
            raise EvaluationError(f"--objects {spec!r}: none of the folder's mesh files can be imported")
        if not np.isfinite(target_size) or target_size <= 0:
            raise EvaluationError(f"--target-size {target_size!r} must be a positive size in [m]")
        return [_mesh_factory(p, target_size) for p in files]
    names = [s.strip() for s in spec.split(",") if s.strip()]
    unknown = [n for n in names if n not in sim_objects.FAMILIES]
    if not names or unknown:
        raise EvaluationError(
            f"--objects {spec!r}: not a count, a folder or a family list; unknown families {unknown}. "
            f"Available families: {list(sim_objects.FAMILIES)}"
        )
    return [_factory(name, TEST_SEED_OFFSET + 1000 * int(seed) + k) for k, name in enumerate(names)]


def _factory(family: str, seed: int) -> ObjectFactory:
    def make() -> SimObject:
        return sim_objects.make_object(family, seed)

    make.label = f"{family}:{seed}"  # type: ignore[attr-defined]
    return make


def _mesh_factory(path: Path, target_size: float) -> ObjectFactory:
    def make() -> SimObject:
        return sim_objects.load_mesh_object(path, target_size)

    make.label = str(path)  # type: ignore[attr-defined]
    return make
