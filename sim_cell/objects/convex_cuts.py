"""Cut a solid into convex pieces on an adaptive grid, so that no hull bridges a concavity by much.

MuJoCo and FCL collide convex shapes, and the hull of a non-convex piece covers its
concavities: a gripper placed against the true surface of a bowl or a handle starts inside
the hull. Here the solid is cut exactly (manifold3d) into octree cells: a cell is split
into eight while it is larger than `max_cell` or one of its connected pieces is not convex
enough (its hull's extra volume spread over the hull's area, the mean gap, exceeds
`max_gap`), down to `min_cell`. Each piece collides as its hull.

Measured on the user-like mesh set at 0.7 m (`benchmarks/bench_mesh_physics.py`): hulls at
most ~3 mm proud on curved walls (up to ~7 mm right in a thin tray's inside corners), a
few hundred pieces, a few seconds to cut.
"""

from __future__ import annotations

import manifold3d
import numpy as np
import trimesh

from sim_cell.objects.mesh_repair import _from_manifold, _to_manifold

MAX_CELL = 0.25  # [m] largest cell (the gap test bounds the bridging of curvature)
MIN_CELL = 0.01  # [m] cells are not split below this
MAX_GAP = 0.0005  # [m] largest mean gap between a piece and its hull
MIN_VOLUME = 1e-9  # [m^3] slivers left by a cut are dropped (MuJoCo refuses a flat mesh)


def convex_cuts(solid_mesh: trimesh.Trimesh, max_cell: float = MAX_CELL, min_cell: float = MIN_CELL,
                max_gap: float = MAX_GAP) -> list[trimesh.Trimesh]:  # fmt: skip
    """Convex hulls of the pieces of the watertight `solid_mesh` [m] cut on an adaptive grid (see module doc)."""

    root = _to_manifold(solid_mesh)
    if root is None:
        raise ValueError("convex_cuts needs a watertight manifold solid")
    lo = np.asarray(solid_mesh.bounds[0], dtype=np.float64)
    stack = [(root, lo, float(solid_mesh.extents.max()) * (1 + 1e-6))]
    hulls = []
    while stack:
        part, corner, size = stack.pop()
        pieces = part.decompose()
        piece_hulls = [piece.hull() for piece in pieces]
        convex_enough = size <= max_cell and all(
            (hull.volume() - piece.volume()) <= max_gap * hull.surface_area()
            for piece, hull in zip(pieces, piece_hulls)
        )
        if convex_enough or size / 2 < min_cell:
            hulls += piece_hulls
            continue
        half = size / 2
        cube = manifold3d.Manifold.cube([half, half, half])
        for offset in np.ndindex(2, 2, 2):
            child_corner = corner + half * np.asarray(offset)
            child = part ^ cube.translate(child_corner.tolist())
            if not child.is_empty():
                stack.append((child, child_corner, half))
    return [_from_manifold(hull) for hull in hulls if hull.volume() > MIN_VOLUME]
