"""Flat families: picture frame and long board.

A gripper taking a flat object from above needs its fingertips (25 mm below the pad
centre of a 2F-140) clear of the table, so these stand proud of it: frames are deep
shadow-box mouldings or stand upright on feet, planks rest on cleats, beams are thick.
"""

from __future__ import annotations

import numpy as np

from sim_cell.objects.family_build import OVERLAP, SOFTWOOD, FamilyBuild
from sim_cell.objects.primitive import Primitive

box_between = Primitive.box_between


def _frame_bars(length: float, height: float, bar: float, depth: float) -> list[Primitive]:
    """Four bars of a frame `length` x `height` (x, z) and `depth` thick (y), bottom edge on z = 0."""
    x, y = length / 2, depth / 2
    return [
        box_between((-x, -y, 0.0), (x, y, bar)),
        box_between((-x, -y, height - bar), (x, y, height)),
        box_between((-x, -y, bar - OVERLAP), (-x + bar, y, height - bar + OVERLAP)),
        box_between((x - bar, -y, bar - OVERLAP), (x, y, height - bar + OVERLAP)),
    ]


def picture_frame(rng: np.random.Generator, size: float) -> FamilyBuild:
    """An empty picture or mirror frame: moulding bars 40-80 mm wide.

    Half stand upright on two feet (bars 20-30 mm thick); half lie flat as deep shadow-box
    frames (50-70 mm moulding depth).
    """
    length = size
    height = length * rng.uniform(0.6, 0.85)
    bar = rng.uniform(0.04, 0.08)
    if rng.random() < 0.5:
        depth = rng.uniform(0.02, 0.03)
        foot_h, foot_len = rng.uniform(0.02, 0.03), min(rng.uniform(0.16, 0.25), 0.9 * length)
        parts = [p.moved(_lift(foot_h - OVERLAP)) for p in _frame_bars(length, height - foot_h, bar, depth)]
        for xc in (-length / 2 + 1.5 * bar, length / 2 - 1.5 * bar):
            parts.append(box_between((xc - 0.025, -foot_len / 2, 0.0), (xc + 0.025, foot_len / 2, foot_h)))
    else:
        depth = rng.uniform(0.05, 0.07)
        R = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])  # lay the frame's x-z plane flat
        T = np.eye(4)
        T[:3, :3] = R
        parts = [p.moved(T) for p in _frame_bars(length, height, bar, depth)]
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))


def _lift(dz: float) -> np.ndarray:
    T = np.eye(4)
    T[2, 3] = dz
    return T


def long_board(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A long piece of timber: a plank (80-130 x 20-35 mm) on two cleats, or a beam lying flat (70-120 x 45-70 mm)."""
    length = size
    x = length / 2
    if rng.random() < 0.5:
        width, t = rng.uniform(0.08, 0.13), rng.uniform(0.02, 0.035)
        cleat_h = rng.uniform(0.03, 0.045)
        parts = [box_between((-x, -width / 2, cleat_h), (x, width / 2, cleat_h + t))]
        for xc in (-length / 3, length / 3):
            parts.append(box_between((xc - 0.02, -width / 2, 0.0), (xc + 0.02, width / 2, cleat_h + OVERLAP)))
    else:
        width, t = rng.uniform(0.07, 0.12), rng.uniform(0.045, 0.07)
        parts = [box_between((-x, -width / 2, 0.0), (x, width / 2, t))]
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))
