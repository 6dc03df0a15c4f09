"""Flat families: picture frame and long board, lying on their broad face."""

from __future__ import annotations

import numpy as np

from sim_cell.objects.family_build import OVERLAP, SOFTWOOD, FamilyBuild
from sim_cell.objects.primitive import Primitive

box_between = Primitive.box_between


def picture_frame(rng: np.random.Generator, size: float) -> FamilyBuild:
    """An empty picture or mirror frame lying flat: four moulding bars 40-80 mm wide, 20-30 mm thick."""
    length = size
    width = length * rng.uniform(0.6, 0.85)
    bar, t = rng.uniform(0.04, 0.08), rng.uniform(0.02, 0.03)
    x, y = length / 2, width / 2
    parts = [
        box_between((-x, -y, 0.0), (x, -y + bar, t)),
        box_between((-x, y - bar, 0.0), (x, y, t)),
        box_between((-x, -y + bar - OVERLAP, 0.0), (-x + bar, y - bar + OVERLAP, t)),
        box_between((x - bar, -y + bar - OVERLAP, 0.0), (x, y - bar + OVERLAP, t)),
    ]
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))


def long_board(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A plank 80-130 mm wide, 25-45 mm thick; half of them stand on two cleats so an edge is free."""
    length = size
    width, t = rng.uniform(0.08, 0.13), rng.uniform(0.025, 0.045)
    cleat_h = rng.uniform(0.025, 0.035) if rng.random() < 0.5 else 0.0
    x = length / 2
    parts = [box_between((-x, -width / 2, cleat_h), (x, width / 2, cleat_h + t))]
    if cleat_h > 0:
        for xc in (-length / 3, length / 3):
            parts.append(box_between((xc - 0.02, -width / 2, 0.0), (xc + 0.02, width / 2, cleat_h + OVERLAP)))
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))
