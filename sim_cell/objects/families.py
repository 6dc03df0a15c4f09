"""The table of procedural object families and `make_object`, the one way to build one."""

from __future__ import annotations

import zlib
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from sim_cell.errors import ObjectError
from sim_cell.objects import boards, containers, furniture
from sim_cell.objects.family_build import FamilyBuild
from sim_cell.objects.sim_object import SimObject, build_object

SIZE_LIMITS = (0.3, 1.2)  # [m] largest extent of any generated object
MAX_MASS = 4.0  # [kg] two UR5e (5 kg payload each, 1 kg gripper) hold this with margin


class Family(NamedTuple):
    """A family: its builder and the range its size (largest extent [m]) is drawn from."""

    build: Callable[[np.random.Generator, float], FamilyBuild]
    size_range: tuple[float, float]


_FAMILIES: dict[str, Family] = {
    "chair": Family(furniture.chair, (0.65, 1.0)),
    "stool": Family(furniture.stool, (0.4, 0.75)),
    "open_bin": Family(containers.open_bin, (0.35, 0.8)),
    "shelf": Family(furniture.shelf, (0.6, 1.2)),
    "toy_box": Family(containers.toy_box, (0.45, 0.8)),
    "picture_frame": Family(boards.picture_frame, (0.35, 1.0)),
    "step_stair": Family(furniture.step_stair, (0.4, 0.8)),
    "table": Family(furniture.table, (0.5, 1.0)),
    "long_board": Family(boards.long_board, (0.7, 1.2)),
    "barrel": Family(containers.barrel, (0.4, 0.8)),
    "crate": Family(containers.crate, (0.4, 0.7)),
    "tote": Family(containers.tote, (0.45, 0.7)),
    "bench": Family(furniture.bench, (0.8, 1.2)),
    "cabinet": Family(furniture.cabinet, (0.4, 0.7)),
    "tray": Family(containers.tray, (0.4, 0.75)),
    "suitcase": Family(containers.suitcase, (0.5, 0.75)),
    "drawer": Family(containers.drawer, (0.35, 0.6)),
    "ladder": Family(furniture.ladder, (0.8, 1.2)),
}

FAMILIES: tuple[str, ...] = tuple(_FAMILIES)


def family_rng(family: str, seed: int) -> np.random.Generator:
    """The generator of object `seed` of `family` (different families draw different streams)."""
    return np.random.default_rng([int(seed), zlib.crc32(family.encode())])


def make_object(family: str, seed: int, size: float | None = None) -> SimObject:
    """Build object number `seed` of `family`, named like "chair_0007".

    size: its largest extent [m], within `SIZE_LIMITS`; drawn from the family's range when None.
    Same family and seed (and size) give an identical object.
    """
    if family not in _FAMILIES:
        raise ObjectError(f"object family {family!r} does not exist. Available families: {list(FAMILIES)}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ObjectError(f"seed must be a non-negative integer, got {seed!r}")
    rng = family_rng(family, int(seed))
    entry = _FAMILIES[family]
    drawn = rng.uniform(*entry.size_range)  # drawn always, so `size` does not shift the stream
    if size is None:
        size = drawn
    elif not (np.isfinite(size) and SIZE_LIMITS[0] <= size <= SIZE_LIMITS[1]):
        raise ObjectError(f"size must be within {list(SIZE_LIMITS)} m (largest extent), got {size!r}")
    build = entry.build(rng, float(size))
    name = f"{family}_{int(seed):04d}"
    max_mass = MAX_MASS * rng.uniform(0.7, 1.0)  # heavier than two arms should lift: a lighter effective density
    obj = build_object(name, family, build.parts, build.density, max_mass=max_mass, cavity=build.cavity)
    extent = obj.size
    if not SIZE_LIMITS[0] - 1e-6 <= extent <= SIZE_LIMITS[1] + 1e-6:
        raise ObjectError(f"{name}: built {extent:.3f} m across, outside {list(SIZE_LIMITS)} m; pick another size")
    return obj
