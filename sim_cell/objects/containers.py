"""Container families: open bin, tote, crate, tray, drawer, closed toy box, suitcase, barrel.

Walls are 15-25 mm thick so a 2F-140 can close on a rim; closed boxes carry bar handles
standing off their walls. Closed boxes are modelled solid (exact, simple collision) and
report their hollow interior as a `cavity` box, so their mass properties are those of the walls.
"""

from __future__ import annotations

import numpy as np

from sim_cell.objects.family_build import ABS_SHELL, OVERLAP, PLASTIC_THICK_WALL, PLYWOOD, SOFTWOOD, FamilyBuild
from sim_cell.objects.primitive import Primitive
from spatial import yaw_rotation

box_between = Primitive.box_between


def _open_box(length: float, width: float, height: float, wall: float, bottom: float) -> list[Primitive]:
    """Bottom plate and four walls of an open-topped box centred on the z axis, floor at z = 0."""
    x, y = length / 2, width / 2
    return [
        box_between((-x, -y, 0.0), (x, y, bottom)),
        box_between((-x, -y, bottom - OVERLAP), (-x + wall, y, height)),
        box_between((x - wall, -y, bottom - OVERLAP), (x, y, height)),
        box_between((-x + wall - OVERLAP, -y, bottom - OVERLAP), (x - wall + OVERLAP, -y + wall, height)),
        box_between((-x + wall - OVERLAP, y - wall, bottom - OVERLAP), (x - wall + OVERLAP, y, height)),
    ]


def _bar_handle(
    x_wall: float, direction: float, z: float, length: float, standoff: float, radius: float
) -> list[Primitive]:
    """A round bar along y on two standoff blocks, outside the wall at x = `x_wall` (facing `direction` = +-1)."""
    x_bar = x_wall + direction * (standoff + radius)
    parts = []
    for y in (-length / 2 + 0.015, length / 2 - 0.015):
        x_lo, x_hi = sorted((x_wall - direction * OVERLAP, x_bar))
        parts.append(box_between((x_lo, y - 0.012, z - 0.012), (x_hi, y + 0.012, z + 0.012)))
    parts.append(Primitive.cylinder(radius, length, (x_bar, 0.0, z), axis=(0, 1, 0)))
    return parts


def open_bin(rng: np.random.Generator, size: float) -> FamilyBuild:
    """An open storage bin: bottom and four walls."""
    length = size
    width = length * rng.uniform(0.6, 0.85)
    height = length * rng.uniform(0.4, 0.75)
    wall = rng.uniform(0.015, 0.02)
    return FamilyBuild(_open_box(length, width, height, wall, wall), rng.uniform(*PLASTIC_THICK_WALL))


def tote(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A stacking tote: open box with an outward lip round the rim, wider ledges at the ends as handles."""
    length = size
    width = length * rng.uniform(0.6, 0.75)
    height = length * rng.uniform(0.4, 0.6)
    wall = rng.uniform(0.015, 0.018)
    lip, ledge, lip_t = rng.uniform(0.015, 0.025), rng.uniform(0.04, 0.055), rng.uniform(0.015, 0.02)
    x, y = length / 2 - ledge, width / 2 - lip  # the body sits inside the lip
    parts = _open_box(2 * x, 2 * y, height, wall, wall)
    z0 = height - lip_t
    parts += [
        box_between((-x - ledge, -y - lip, z0), (-x + OVERLAP, y + lip, height)),
        box_between((x - OVERLAP, -y - lip, z0), (x + ledge, y + lip, height)),
        box_between((-x, -y - lip, z0), (x, -y + OVERLAP, height)),
        box_between((-x, y - OVERLAP, z0), (x, y + lip, height)),
    ]
    return FamilyBuild(parts, rng.uniform(*PLASTIC_THICK_WALL))


def crate(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A slatted wooden crate: corner posts, horizontal wall slats with gaps, bottom slats."""
    length = size
    width = length * rng.uniform(0.6, 0.8)
    height = length * rng.uniform(0.45, 0.65)
    post, slat_t = rng.uniform(0.03, 0.04), rng.uniform(0.015, 0.02)
    n_rows = int(rng.integers(2, 4))
    slat_h = height / n_rows * rng.uniform(0.55, 0.75)
    x, y = length / 2, width / 2
    parts = []
    for sx in (-1, 1):
        for sy in (-1, 1):  # corner posts, just inside the slats
            cx, cy = sx * (x - slat_t - post / 2 + OVERLAP), sy * (y - slat_t - post / 2 + OVERLAP)
            parts.append(box_between((cx - post / 2, cy - post / 2, 0.0), (cx + post / 2, cy + post / 2, height)))
    tops = height - np.arange(n_rows) * (height - slat_h) / max(n_rows - 1, 1)
    for top in tops:
        z0 = top - slat_h
        parts += [
            box_between((-x, -y, z0), (x, -y + slat_t, top)),
            box_between((-x, y - slat_t, z0), (x, y, top)),
            box_between((-x, -y + slat_t - OVERLAP, z0), (-x + slat_t, y - slat_t + OVERLAP, top)),
            box_between((x - slat_t, -y + slat_t - OVERLAP, z0), (x, y - slat_t + OVERLAP, top)),
        ]
    n_bottom = int(rng.integers(3, 6))
    slat_w = (2 * y - 2 * slat_t) / n_bottom * rng.uniform(0.6, 0.85)
    for yc in np.linspace(-y + slat_t + slat_w / 2, y - slat_t - slat_w / 2, n_bottom):
        parts.append(
            box_between((-x + slat_t - OVERLAP, yc - slat_w / 2, 0.0), (x - slat_t + OVERLAP, yc + slat_w / 2, slat_t))
        )
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))


def tray(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A serving tray: bottom, low rim, raised bar handles at both ends."""
    length = size
    width = length * rng.uniform(0.55, 0.75)
    rim_h = rng.uniform(0.05, 0.08)
    wall = rng.uniform(0.015, 0.02)
    handle_len = min(rng.uniform(0.12, 0.18), 0.8 * width)
    standoff = rng.uniform(0.03, 0.04)
    radius = rng.uniform(0.011, 0.015)
    body = length - 2 * (standoff + 2 * radius)  # the handles fit within `size`
    parts = _open_box(body, width, rim_h, wall, wall)
    z = rim_h - radius
    parts += _bar_handle(-body / 2, -1.0, z, handle_len, standoff, radius)
    parts += _bar_handle(body / 2, 1.0, z, handle_len, standoff, radius)
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))


def drawer(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A drawer pulled out of its cabinet: open box, a front panel overhanging it, a bar handle on the front."""
    depth = size  # front to back, along x
    width = depth * rng.uniform(0.7, 1.0)
    height = rng.uniform(0.12, 0.22)
    wall = rng.uniform(0.015, 0.018)
    front_t, lip = rng.uniform(0.018, 0.022), rng.uniform(0.01, 0.02)
    standoff, radius = rng.uniform(0.03, 0.04), rng.uniform(0.01, 0.013)
    body = depth - front_t - standoff - 2 * radius
    width_body = width - 2 * lip
    parts = [
        p.moved(_shift(-(front_t + standoff + 2 * radius) / 2, 0.0))
        for p in _open_box(body, width_body, height - lip, wall, wall)
    ]
    x_front = body / 2 - (front_t + standoff + 2 * radius) / 2
    parts.append(box_between((x_front - OVERLAP, -width / 2, 0.0), (x_front + front_t, width / 2, height)))
    handle_len = min(rng.uniform(0.12, 0.2), 0.7 * width)
    parts += _bar_handle(x_front + front_t, 1.0, height * rng.uniform(0.5, 0.65), handle_len, standoff, radius)
    return FamilyBuild(parts, rng.uniform(*PLYWOOD))


def _shift(dx: float, dy: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, 3] = dx, dy
    return T


def toy_box(rng: np.random.Generator, size: float) -> FamilyBuild:
    """A closed wooden toy chest: box with an overhanging lid and bar handles on both ends."""
    length = size
    width = length * rng.uniform(0.55, 0.75)
    height = length * rng.uniform(0.5, 0.7)
    wall = 0.015
    lid_t, overhang = rng.uniform(0.02, 0.025), rng.uniform(0.015, 0.025)
    standoff, radius = rng.uniform(0.035, 0.045), rng.uniform(0.012, 0.015)
    body_x = length / 2 - overhang
    body_y = width / 2 - overhang
    handle_out = standoff + 2 * radius
    body_x = min(body_x, length / 2 - handle_out)
    body_top = height - lid_t
    parts = [
        box_between((-body_x, -body_y, 0.0), (body_x, body_y, body_top + OVERLAP)),
        box_between((-body_x - overhang, -body_y - overhang, body_top), (body_x + overhang, body_y + overhang, height)),
    ]
    handle_len = min(rng.uniform(0.12, 0.16), 1.6 * body_y)
    z = body_top * rng.uniform(0.6, 0.75)
    parts += _bar_handle(-body_x, -1.0, z, handle_len, standoff, radius)
    parts += _bar_handle(body_x, 1.0, z, handle_len, standoff, radius)
    cavity = box_between((-body_x + wall, -body_y + wall, wall), (body_x - wall, body_y - wall, body_top - wall))
    return FamilyBuild(parts, rng.uniform(*PLYWOOD), cavity=cavity)


def suitcase(rng: np.random.Generator, size: float) -> FamilyBuild:
    """An upright hard-shell suitcase: shell body, carry handle on top and on one side, four wheels."""
    height = size
    length = height * rng.uniform(0.6, 0.75)
    width = rng.uniform(0.18, 0.26)
    shell = 0.003
    wheel_r = rng.uniform(0.022, 0.03)
    z_body = 2 * wheel_r - 0.008
    handle_h, radius = rng.uniform(0.035, 0.045), 0.012
    body_top = height - handle_h - 2 * radius
    x, y = length / 2, width / 2
    parts = [box_between((-x, -y, z_body), (x, y, body_top))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            centre = (sx * (x - wheel_r - 0.01), sy * (y - 0.02), wheel_r)
            parts.append(Primitive.cylinder(wheel_r, 0.02, centre, axis=(0, 1, 0)))
            parts.append(
                box_between(
                    (centre[0] - 0.008, centre[1] - 0.006, wheel_r),
                    (centre[0] + 0.008, centre[1] + 0.006, z_body + OVERLAP),
                )
            )
    handle_len = min(rng.uniform(0.12, 0.16), 0.8 * length)
    for xc in (-handle_len / 2 + 0.015, handle_len / 2 - 0.015):  # top handle posts
        parts.append(box_between((xc - 0.012, -0.012, body_top - OVERLAP), (xc + 0.012, 0.012, body_top + handle_h)))
    parts.append(
        Primitive.cylinder(radius, handle_len, (0.0, 0.0, body_top + handle_h + radius - 0.002), axis=(1, 0, 0))
    )
    # a side handle on the +x end, bar along y
    parts += _bar_handle(x, 1.0, (z_body + body_top) / 2, min(handle_len, 0.8 * width), 0.03, radius)
    cavity = box_between((-x + shell, -y + shell, z_body + shell), (x - shell, y - shell, body_top - shell))
    return FamilyBuild(parts, rng.uniform(*ABS_SHELL), cavity=cavity)


def barrel(rng: np.random.Generator, size: float) -> FamilyBuild:
    """An open-topped barrel of 16-24 box staves round a polygon, the bottom set up inside (a chime)."""
    radius = 0.5 * size * rng.uniform(0.55, 0.9)  # the height, `size`, stays the largest extent
    height = size
    n = int(rng.integers(16, 25))
    t = rng.uniform(0.018, 0.025)
    half_chord = radius * np.tan(np.pi / n) * 1.03  # outer faces meet at the polygon corners, overlapping a little
    parts = []
    for k in range(n):
        a = 2 * np.pi * k / n
        R = yaw_rotation(a)
        centre = R @ np.array([radius - t / 2, 0.0, height / 2])
        parts.append(Primitive.box((t, 2 * half_chord, height), centre, R))
    chime, bottom_t = rng.uniform(0.015, 0.04), rng.uniform(0.018, 0.025)
    parts.append(Primitive.cylinder(radius - t + 0.006, bottom_t, (0.0, 0.0, chime + bottom_t / 2)))
    return FamilyBuild(parts, rng.uniform(*SOFTWOOD))
