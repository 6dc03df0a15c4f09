"""Seeded variants of the user-like meshes, for training data (`cell dataset --mesh-dir`).

The evaluation set (`user_meshes.USER_MESHES`, `cell eval --objects DIR`) holds one fixed
shape of each kind. The variants here draw each kind's proportions, wall thicknesses and
lumps from a seed, so the network trains on open scans, several overlapping shells, thin
and flat parts and concave handles without seeing the evaluation shapes themselves. Each
variant is written in the unit and format of its kind's evaluation entry, so the import
repairs it (closing, thickening, uniting shells) as it repairs a user's file.

    .venv/bin/python -m sim_cell.objects.training_meshes --out DIR --count N [--seed S]

Variant i of seed S is drawn from `default_rng([S, i])`: a file does not depend on how many
are written. The dataset scales every mesh to its own random size, so only shapes and
proportions matter here.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path

import numpy as np
import trimesh

from sim_cell.objects.user_meshes import (
    USER_MESHES,
    basket_with_handles,
    blob_with_holes,
    bowl,
    chair_of_boxes,
    crate_open_top,
    frame_flat,
    pail_with_handle,
    scan_missing_bottom,
    teddy_of_hulls,
    tray_thin,
    write_shells,
)

Variant = Callable[[np.random.Generator], list[trimesh.Trimesh]]


def _lump_seed(rng: np.random.Generator) -> int:
    return int(rng.integers(1_000, 2**31))  # far from the evaluation blobs' seeds (3, 7, 11)


def _crate(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    return crate_open_top((rng.uniform(0.4, 0.8), rng.uniform(0.3, 0.5), rng.uniform(0.2, 0.45)))


def _scan(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    return scan_missing_bottom(
        (rng.uniform(0.2, 0.35), rng.uniform(0.05, 0.1), rng.uniform(0.045, 0.08)), _lump_seed(rng)
    )


def _holed_blob(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    radii = (rng.uniform(0.2, 0.3), rng.uniform(0.06, 0.12), rng.uniform(0.05, 0.09))
    return blob_with_holes(radii, _lump_seed(rng), _lump_seed(rng))


def _chair(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    seat_z = rng.uniform(0.38, 0.5)
    return chair_of_boxes(rng.uniform(0.18, 0.26), seat_z, seat_z + rng.uniform(0.35, 0.5))


def _teddy(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    return teddy_of_hulls((rng.uniform(0.8, 1.3), rng.uniform(0.8, 1.3), rng.uniform(0.8, 1.2)))


def _tray(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    size = (rng.uniform(0.45, 0.75), rng.uniform(0.3, 0.5), rng.uniform(0.04, 0.09))
    return tray_thin(size, rng.uniform(0.005, 0.012))


def _frame(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    size = (rng.uniform(0.5, 0.9), rng.uniform(0.35, 0.6))
    return frame_flat(size, rng.uniform(0.05, 0.12))


def _pail(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    r_bottom = rng.uniform(0.11, 0.17)
    return pail_with_handle(
        r_bottom, r_bottom + rng.uniform(0.0, 0.06), rng.uniform(0.3, 0.45), rng.uniform(0.008, 0.016)
    )


def _basket(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    size = (rng.uniform(0.4, 0.65), rng.uniform(0.26, 0.42), rng.uniform(0.18, 0.34))
    return basket_with_handles(size, rng.uniform(0.01, 0.02))


def _bowl(rng: np.random.Generator) -> list[trimesh.Trimesh]:
    return bowl(rng.uniform(0.07, 0.13), rng.uniform(0.1, 0.2), rng.uniform(0.1, 0.22), rng.uniform(0.01, 0.02))


VARIANTS: dict[str, Variant] = {
    "crate_open_top": _crate,
    "scan_missing_bottom": _scan,
    "blob_with_holes": _holed_blob,
    "chair_of_boxes": _chair,
    "teddy_of_hulls": _teddy,
    "tray_thin": _tray,
    "frame_flat": _frame,
    "pail_with_handle": _pail,
    "basket_with_handles": _basket,
    "bowl": _bowl,
}
"""A variant for every kind of `USER_MESHES`, by its name."""


def write_training_meshes(out: str | Path, count: int, seed: int = 0) -> list[Path]:
    """Write `count` variants, the kinds of `USER_MESHES` in turn, as `out`/NNNNN_<kind>.<fmt>."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for index in range(int(count)):
        entry = USER_MESHES[index % len(USER_MESHES)]
        shells = VARIANTS[entry.name](np.random.default_rng([int(seed), index]))
        path = out / f"{index:05d}_{entry.name}.{entry.fmt}"
        write_shells(shells, path, entry.fmt, entry.unit)
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, metavar="DIR", help="folder to write the mesh files into")
    parser.add_argument("--count", required=True, type=int, metavar="N", help="number of meshes")
    parser.add_argument("--seed", type=int, default=0, metavar="S", help="seed of the variants (default 0)")
    args = parser.parse_args(argv)
    if args.count < 1:
        parser.error(f"--count {args.count}: need at least one mesh")
    paths = write_training_meshes(args.out, args.count, args.seed)
    print(f"{len(paths)} training meshes in {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
