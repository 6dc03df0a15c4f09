"""What a family builder returns, and the materials the families are made of."""

from __future__ import annotations

from typing import NamedTuple

from sim_cell.objects.primitive import Primitive

OVERLAP = 0.002  # [m] parts that join overlap by this much, so their union is one solid

# Densities [kg/m^3] as (low, high) ranges sampled per object.
SOFTWOOD = (420.0, 560.0)  # pine, spruce, poplar
PLYWOOD = (520.0, 650.0)
# Moulded plastic bins and trays have 2-4 mm walls; ours are 15-20 mm so they stay graspable
# and collide robustly, so the density is scaled down to give the real mass.
PLASTIC_THICK_WALL = (250.0, 350.0)
ABS_SHELL = (950.0, 1100.0)  # hard-shell suitcase plastic


class FamilyBuild(NamedTuple):
    """A family builder's output.

    parts: solid primitives in any frame (re-centred later).
    density: material density [kg/m^3].
    cavity: the hollow interior of a closed box, modelled solid for collision (a box in
        the parts' frame, inside them); mass, centre of mass and inertia are computed for
        the walls only (`sim_object.build_object`).
    """

    parts: list[Primitive]
    density: float
    cavity: Primitive | None = None
