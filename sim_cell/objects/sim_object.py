"""A rigid object for the simulated cell: mesh, solid parts, mass properties, MJCF.

Object frame: origin at the centre of the bottom face of the mesh's axis-aligned
bounding box, z up as the object would stand.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

from sim_cell.errors import ObjectError
from sim_cell.objects.primitive import Primitive, rotation_to_quat
from spatial import pose


@dataclass(frozen=True, eq=False)
class SimObject:
    """A rigid object in its object frame.

    name: e.g. "chair_0007"; family: e.g. "chair" ("mesh" for imported meshes).
    mesh: watertight triangle mesh [m], object frame.
    parts: solid primitives whose union is `mesh` (for imported meshes: convex pieces and
        closed non-convex `sdf` pieces, see `sim_cell.objects.mesh_import`).
    convex_pieces: one closed trimesh per part (convex, except for `sdf` parts).
    mass [kg], com (3,) [m] object frame, inertia (3, 3) [kg m^2] about the com, object axes.
    density [kg/m^3]: mass / mesh volume (an effective density for thin-walled shells).
    repairs: what the mesh import did to make the file a solid (empty: nothing, or procedural).
    """

    name: str
    family: str
    mesh: trimesh.Trimesh = field(repr=False)
    parts: tuple[Primitive, ...] = field(repr=False)
    convex_pieces: list[trimesh.Trimesh] = field(repr=False)
    mass: float
    com: np.ndarray = field(repr=False)
    inertia: np.ndarray = field(repr=False)
    density: float
    repairs: tuple[str, ...] = ()

    @property
    def extents(self) -> np.ndarray:
        """(3,) bounding-box size along the object axes [m]."""
        return self.mesh.extents.copy()

    @property
    def size(self) -> float:
        """Largest bounding-box extent [m]."""
        return float(self.mesh.extents.max())

    @property
    def volume(self) -> float:
        """[m^3]"""
        return float(self.mesh.volume)

    def mesh_in_world(self, T_world_object: np.ndarray) -> trimesh.Trimesh:
        """A copy of the mesh moved to `T_world_object`."""
        return self.mesh.copy().apply_transform(np.asarray(T_world_object, dtype=np.float64))

    def mjcf_assets(self, name: str) -> str:
        """`<asset>` children the body needs (mesh assets of convex and sdf pieces); "" for primitive objects.

        Insert these inside the model's `<asset>` element, with the same `name` as `mjcf_body`.
        """
        return "".join(part.mjcf_asset(f"{name}_mesh{i}") for i, part in enumerate(self.parts))

    def mjcf_body(
        self,
        name: str,
        T_world_object: np.ndarray,
        free: bool = True,
        geom_attributes: str = 'friction="1.0 0.005 0.0001" condim="4"',
        rgba: str = "0.72 0.55 0.35 1",
    ) -> str:
        """A MuJoCo `<body>` at `T_world_object` with one geom per part.

        The body's `<inertial>` is set explicitly from this object's mass, com and inertia,
        so MuJoCo's mass properties equal ours (the geoms overlap where parts join; MuJoCo
        would count those overlaps twice if it computed inertia from the geoms).
        With `free`, the body has a `<freejoint name="{name}_free"/>`. Geoms are named
        `{name}_geom{i}`.
        """
        T = np.asarray(T_world_object, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ObjectError(f"T_world_object must be a finite (4, 4) pose, got shape {T.shape}")
        pos = " ".join(f"{v:.9g}" for v in T[:3, 3])
        quat = " ".join(f"{v:.9g}" for v in rotation_to_quat(T[:3, :3]))
        I = self.inertia
        fullinertia = " ".join(f"{v:.9g}" for v in (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]))
        com = " ".join(f"{v:.9g}" for v in self.com)
        lines = [f'<body name="{name}" pos="{pos}" quat="{quat}">']
        if free:
            lines.append(f'<freejoint name="{name}_free"/>')
        lines.append(f'<inertial pos="{com}" mass="{self.mass:.9g}" fullinertia="{fullinertia}"/>')
        attributes = f'{geom_attributes} rgba="{rgba}"'
        lines += [
            part.mjcf_geom(f"{name}_geom{i}", attributes=attributes, mesh_asset=f"{name}_mesh{i}")
            for i, part in enumerate(self.parts)
        ]
        lines.append("</body>")
        return "\n".join(lines)

    def mjcf_model(self, T_world_object: np.ndarray | None = None, name: str = "object") -> str:
        """A stand-alone MuJoCo model holding only this object (with a free joint), for checks."""
        T = np.eye(4) if T_world_object is None else T_world_object
        assets = self.mjcf_assets(name)
        return (
            f'<mujoco model="{self.name}"><asset>{assets}</asset><worldbody>'
            f"{self.mjcf_body(name, T)}</worldbody></mujoco>"
        )


def union_mesh(meshes: list[trimesh.Trimesh], what: str) -> trimesh.Trimesh:
    """Boolean union of watertight part meshes (manifold3d); raise `ObjectError` if not watertight."""
    try:
        mesh = trimesh.boolean.union(meshes, engine="manifold") if len(meshes) > 1 else meshes[0].copy()
    except Exception:
        mesh = trimesh.util.concatenate(meshes)
        mesh.merge_vertices()
    if not mesh.is_watertight or not mesh.is_volume:
        raise ObjectError(f"{what}: the union of its {len(meshes)} parts is not a watertight solid")
    return mesh


def recentre_transform(mesh: trimesh.Trimesh) -> np.ndarray:
    """T_object_mesh moving a mesh so its bounding-box bottom centre is the origin."""
    lo, hi = mesh.bounds
    return pose(translation=(-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]))


def mass_properties(mesh: trimesh.Trimesh, density: float) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass [kg], com (3,) [m], inertia (3, 3) about the com [kg m^2]) of a uniform solid."""
    props = mesh.mass_properties  # unit density
    volume = float(props["volume"])
    if not volume > 0:
        raise ObjectError(f"mesh volume is {volume:.3g} m^3; a solid needs a positive volume")
    inertia = np.asarray(props["inertia"], dtype=np.float64) * density
    return volume * density, np.asarray(props["center_mass"], dtype=np.float64), (inertia + inertia.T) / 2


def shifted_inertia(inertia: np.ndarray, mass: float, offset: np.ndarray) -> np.ndarray:
    """Inertia (3, 3) about a point `offset` (3,) [m] away from the com, from the inertia about the com."""
    d = np.asarray(offset, dtype=np.float64)
    return inertia + mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))


def hollow_mass_properties(
    mesh: trimesh.Trimesh, cavity: trimesh.Trimesh, density: float
) -> tuple[float, np.ndarray, np.ndarray]:
    """(mass, com, inertia about the com) of `mesh` [uniform `density`] with the solid `cavity` taken out."""
    m_full, c_full, I_full = mass_properties(mesh, density)
    m_hole, c_hole, I_hole = mass_properties(cavity, density)
    mass = m_full - m_hole
    if not mass > 0:
        raise ObjectError(f"a cavity of {m_hole / density:.3g} m^3 leaves no walls in {m_full / density:.3g} m^3")
    com = (m_full * c_full - m_hole * c_hole) / mass
    inertia = shifted_inertia(I_full, m_full, com - c_full) - shifted_inertia(I_hole, m_hole, com - c_hole)
    return mass, com, (inertia + inertia.T) / 2


def build_object(
    name: str,
    family: str,
    parts: list[Primitive],
    density: float,
    max_mass: float | None = None,
    cavity: Primitive | None = None,
) -> SimObject:
    """A `SimObject` from solid parts given in any frame: union mesh, re-centred, mass properties.

    density: material density [kg/m^3].
    max_mass: [kg] when given, the density is lowered so the mass does not exceed it (an
        effective density, e.g. for hollow-core panels or the thickened walls of plastic bins).
    cavity: a box inside the parts (same frame) that is hollow in reality (a closed box
        modelled solid for collision): mass, com and inertia are those of the walls, and
        `SimObject.density` is the effective mass / volume of the mesh.
    """
    if not parts:
        raise ObjectError(f"{name}: an object needs at least one part")
    if not (np.isfinite(density) and density > 0):
        raise ObjectError(f"{name}: density must be a positive number [kg/m^3], got {density!r}")
    mesh = union_mesh([part.to_mesh() for part in parts], name)
    if mesh.body_count != 1:
        raise ObjectError(f"{name}: its parts form {mesh.body_count} separate bodies; they must touch")
    T_object_built = recentre_transform(mesh)
    mesh.apply_transform(T_object_built)
    parts = tuple(part.moved(T_object_built) for part in parts)
    if cavity is None:
        mass, com, inertia = mass_properties(mesh, density)
    else:
        mass, com, inertia = hollow_mass_properties(mesh, cavity.moved(T_object_built).to_mesh(), density)
    if max_mass is not None and mass > max_mass:
        scale = max_mass / mass
        mass, inertia = mass * scale, inertia * scale
    return SimObject(
        name=name,
        family=family,
        mesh=mesh,
        parts=parts,
        convex_pieces=[part.to_mesh() for part in parts],
        mass=mass,
        com=com,
        inertia=inertia,
        density=mass / float(mesh.volume),
    )
