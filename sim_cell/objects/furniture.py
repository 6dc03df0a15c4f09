"""Furniture families: chair, stool, table, bench, shelf, step stair, cabinet, ladder.

Each builder takes a Generator and the object's target size (its largest extent [m]) and
returns a `FamilyBuild`. Boards are 16-35 mm thick and legs 28-50 mm across, so every
object has edges a 2F-140 (140 mm stroke, 65 mm fingers) can close on: seat and top
edges, legs, rails, shelf boards.
"""

from __future__ import annotations

import numpy as np

from sim_cell.objects.family_build import OVERLAP, PLYWOOD, SOFTWOOD, FamilyBuild
from sim_cell.objects.primitive import Primitive

box_between = Primitive.box_between


def _legs(xs: tuple[float, ...], ys: tuple[float, ...], z_top: float, leg: float, round_legs: bool) -> list[Primitive]:
    """Four vertical legs of width `leg` [m] centred at the (x, y) corners, from the floor to `z_top`."""
    parts = []
    for x in xs:
        for y in ys:
            if round_legs:
                parts.append(Primitive.cylinder_between((x, y, 0.0), (x, y, z_top), leg / 2))
            else:
                parts.append(box_between((x - leg / 2, y - leg / 2, 0.0), (x + leg / 2, y + leg / 2, z_top)))
    return parts


def chair(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A four-legged chair facing +x: seat, legs, back posts rising from the rear legs, back rails."""
    height = size
    width = size * rng.uniform(0.45, 0.6)
    depth = width * rng.uniform(0.9, 1.1)
    seat_top = height * rng.uniform(0.5, 0.56)
    seat_t = rng.uniform(0.02, 0.028)
    leg = rng.uniform(0.028, 0.04)
    x_leg = depth / 2 - leg / 2 - rng.uniform(0.0, 0.02)
    y_leg = width / 2 - leg / 2 - rng.uniform(0.0, 0.02)
    seat_bottom = seat_top - seat_t
    parts = [box_between((-depth / 2, -width / 2, seat_bottom), (depth / 2, width / 2, seat_top))]
    parts += _legs((x_leg,), (-y_leg, y_leg), seat_bottom + OVERLAP, leg, False)
    parts += _legs((-x_leg,), (-y_leg, y_leg), height, leg, False)  # rear legs run up as back posts
    rail_t = rng.uniform(0.018, 0.024)
    n_rails = int(rng.integers(1, 4))
    rail_h = rng.uniform(0.05, 0.09)
    back_span = height - seat_top
    for k in range(n_rails):
        top = height - k * (back_span / (n_rails + 0.5))
        parts.append(
            box_between(
                (-x_leg - rail_t / 2, -y_leg + OVERLAP, top - rail_h), (-x_leg + rail_t / 2, y_leg - OVERLAP, top)
            )
        )
    if rng.random() < 0.5:  # side stretchers low between front and rear legs
        z = rng.uniform(0.12, 0.2) * height
        for y in (-y_leg, y_leg):
            parts.append(box_between((-x_leg, y - 0.01, z - 0.015), (x_leg, y + 0.01, z + 0.015)))
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))


def stool(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A round-seated stool on 3 or 4 splayed round legs joined by a ring of rungs."""
    height = size
    radius = min(rng.uniform(0.15, 0.2), 0.45 * size)
    seat_t = rng.uniform(0.025, 0.035)
    leg_r = rng.uniform(0.014, 0.02)
    n_legs = int(rng.integers(3, 5))
    seat_bottom = height - seat_t
    parts = [Primitive.cylinder(radius, seat_t, (0.0, 0.0, height - seat_t / 2))]
    r_top, r_bottom = radius * rng.uniform(0.55, 0.65), radius * rng.uniform(0.8, 0.88)
    angles = 2 * np.pi * np.arange(n_legs) / n_legs + rng.uniform(0, 2 * np.pi)
    rung_z = height * rng.uniform(0.25, 0.4)
    rung_points = []
    for a in angles:
        d = np.array([np.cos(a), np.sin(a), 0.0])
        bottom = r_bottom * d + [0, 0, leg_r]  # the tilted end face stays above the floor
        top = r_top * d + [0, 0, seat_bottom + OVERLAP]
        parts.append(Primitive.cylinder_between(bottom, top, leg_r))
        s = (rung_z - bottom[2]) / (top[2] - bottom[2])
        rung_points.append(bottom + s * (top - bottom))
    for i in range(n_legs):
        parts.append(Primitive.cylinder_between(rung_points[i], rung_points[(i + 1) % n_legs], leg_r * 0.6))
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))


def table(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A small table: top slab, four legs and aprons under the top."""
    length = size
    width = length * rng.uniform(0.5, 0.8)
    height = min(rng.uniform(0.4, 0.7), length)
    top_t = rng.uniform(0.02, 0.03)
    leg = rng.uniform(0.035, 0.05)
    overhang = rng.uniform(0.01, 0.05)
    x_leg, y_leg = length / 2 - overhang - leg / 2, width / 2 - overhang - leg / 2
    top_bottom = height - top_t
    parts = [box_between((-length / 2, -width / 2, top_bottom), (length / 2, width / 2, height))]
    parts += _legs((-x_leg, x_leg), (-y_leg, y_leg), top_bottom + OVERLAP, leg, rng.random() < 0.3)
    apron_h, apron_t = rng.uniform(0.06, 0.09), 0.02
    z0, z1 = top_bottom - apron_h, top_bottom + OVERLAP
    for y in (-y_leg, y_leg):
        parts.append(box_between((-x_leg, y - apron_t / 2, z0), (x_leg, y + apron_t / 2, z1)))
    for x in (-x_leg, x_leg):
        parts.append(box_between((x - apron_t / 2, -y_leg, z0), (x + apron_t / 2, y_leg, z1)))
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))


def bench(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A long bench: seat board on two leg panels, a stretcher board between them."""
    length = size
    depth = min(rng.uniform(0.22, 0.32), length)
    height = rng.uniform(0.35, 0.45)
    seat_t = rng.uniform(0.025, 0.035)
    panel_t = rng.uniform(0.02, 0.03)
    x_panel = length / 2 - rng.uniform(0.08, 0.15)
    inset = rng.uniform(0.0, 0.02)
    seat_bottom = height - seat_t
    parts = [box_between((-length / 2, -depth / 2, seat_bottom), (length / 2, depth / 2, height))]
    for x in (-x_panel, x_panel):
        parts.append(
            box_between(
                (x - panel_t / 2, -depth / 2 + inset, 0.0), (x + panel_t / 2, depth / 2 - inset, seat_bottom + OVERLAP)
            )
        )
    stretcher_h = rng.uniform(0.06, 0.1)
    z = seat_bottom * rng.uniform(0.35, 0.6)
    parts.append(box_between((-x_panel, -0.01, z - stretcher_h / 2), (x_panel, 0.01, z + stretcher_h / 2)))
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))


def shelf(rng: np.random.Generator, size: float) -> FamilyBuild:
    """An open bookshelf: two side panels and 3-6 boards (bottom, top and 1-4 between)."""
    height = size
    width = min(rng.uniform(0.4, 0.7), size)
    depth = rng.uniform(0.2, 0.32)
    t = rng.uniform(0.016, 0.022)
    x_side = width / 2 - t / 2
    parts = [box_between((x - t / 2, -depth / 2, 0.0), (x + t / 2, depth / 2, height)) for x in (-x_side, x_side)]
    n_between = int(rng.integers(1, 5)) if height > 0.5 else 1
    plinth = rng.uniform(0.0, 0.06)
    levels = np.linspace(plinth, height - t, n_between + 2)
    for z in levels:
        parts.append(box_between((-x_side + OVERLAP, -depth / 2, z), (x_side - OVERLAP, depth / 2, z + t)))
    return FamilyBuild(parts, rng.uniform(*PLYWOOD))


def step_stair(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A 2- or 3-step stepladder stool rising along +x: stepped side panels, treads, a rear brace."""
    n = int(rng.integers(2, 4))
    run_total = size
    run = run_total / n
    rise = min(run * rng.uniform(0.85, 1.1), 0.98 * size / n)
    width = min(rng.uniform(0.35, 0.55), size)
    t_panel, t_tread = rng.uniform(0.018, 0.024), rng.uniform(0.02, 0.028)
    nosing = rng.uniform(0.0, 0.015)
    x0 = -run_total / 2
    y_panel = width / 2 - t_panel / 2 - rng.uniform(0.0, 0.02)
    parts = []
    for y in (-y_panel, y_panel):
        for k in range(n):  # the side panel's stepped profile: nested boxes, each from its step to the back
            top = (k + 1) * rise - t_tread + OVERLAP
            parts.append(box_between((x0 + k * run + nosing, y - t_panel / 2, 0.0), (-x0, y + t_panel / 2, top)))
    for k in range(n):
        top = (k + 1) * rise
        back = x0 + (k + 1) * run + (OVERLAP if k < n - 1 else 0.0)
        parts.append(box_between((x0 + k * run, -width / 2, top - t_tread), (back, width / 2, top)))
    brace_h = rng.uniform(0.06, 0.1)
    parts.append(box_between((-x0 - t_panel, -y_panel, 0.03), (-x0, y_panel, 0.03 + brace_h)))
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))


def cabinet(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A small chest of drawers: closed carcass (hollow), overhanging top, drawer fronts with bar handles."""
    height = size
    width = min(rng.uniform(0.35, 0.55), size)
    depth = rng.uniform(0.3, 0.42)
    wall = 0.016
    top_t, overhang = rng.uniform(0.02, 0.025), rng.uniform(0.015, 0.025)
    body_top = height - top_t
    parts = [box_between((-depth / 2, -width / 2, 0.0), (depth / 2, width / 2, body_top + OVERLAP))]
    parts.append(
        box_between((-depth / 2, -width / 2 - overhang, body_top), (depth / 2 + overhang, width / 2 + overhang, height))
    )
    n_drawers = int(rng.integers(2, 4))
    gap = 0.006
    drawer_h = (body_top - 0.04) / n_drawers
    handle_len = min(rng.uniform(0.1, 0.16), 0.6 * width)
    standoff = rng.uniform(0.028, 0.038)
    x_face = depth / 2 + 0.012
    for k in range(n_drawers):
        z0 = 0.04 + k * drawer_h + gap / 2
        z1 = z0 + drawer_h - gap
        parts.append(box_between((depth / 2 - OVERLAP, -width / 2 + 0.01, z0), (x_face, width / 2 - 0.01, z1)))
        zc = (z0 + z1) / 2
        for y in (-handle_len / 2 + 0.01, handle_len / 2 - 0.01):  # standoffs
            parts.append(box_between((x_face - OVERLAP, y - 0.01, zc - 0.01), (x_face + standoff, y + 0.01, zc + 0.01)))
        parts.append(
            box_between(
                (x_face + standoff - 0.002, -handle_len / 2, zc - 0.01),
                (x_face + standoff + 0.016, handle_len / 2, zc + 0.01),
            )
        )
    cavity = box_between(
        (-depth / 2 + wall, -width / 2 + wall, wall), (depth / 2 - wall, width / 2 - wall, body_top - wall)
    )
    return FamilyBuild(parts, rng.uniform(*PLYWOOD), cavity=cavity)


def ladder(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A short wooden ladder lying flat: two rails on edge (60-90 mm tall) joined by round rungs."""
    length = size
    width = rng.uniform(0.3, 0.42)
    rail_h, rail_t = rng.uniform(0.06, 0.09), rng.uniform(0.022, 0.03)
    rung_r = rng.uniform(0.013, 0.017)
    y_rail = width / 2 - rail_t / 2
    parts = [
        box_between((-length / 2, y - rail_t / 2, 0.0), (length / 2, y + rail_t / 2, rail_h)) for y in (-y_rail, y_rail)
    ]
    n_rungs = max(2, int(round(length / rng.uniform(0.25, 0.3))))
    for x in np.linspace(-length / 2 + 0.1, length / 2 - 0.1, n_rungs):
        parts.append(Primitive.cylinder_between((x, -y_rail, rail_h / 2), (x, y_rail, rail_h / 2), rung_r))
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))
