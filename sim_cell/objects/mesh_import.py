"""Import a user mesh (OBJ, STL, PLY, GLB, ...) as a `SimObject`.

The mesh is scaled so its largest extent is `target_size`, moved into the object frame
(bounding-box bottom centre at the origin, its own z axis kept as up) and, when it is not
convex, split into convex pieces by CoACD for physics (MuJoCo, FCL).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from sim_cell.errors import ObjectError
from sim_cell.objects.primitive import Primitive
from sim_cell.objects.sim_object import SimObject, mass_properties, recentre_transform

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
CONVEX_TOLERANCE = 0.01  # a mesh within 1 % of its hull's volume counts as convex


def _read_mesh(path: Path) -> trimesh.Trimesh:
    if not path.is_file():
        raise ObjectError(f"mesh file {str(path)!r} does not exist")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ObjectError(f"mesh file {str(path)!r} has suffix {path.suffix!r}. Allowed suffixes: {list(MESH_SUFFIXES)}")
    try:
        loaded = trimesh.load(path, force="mesh")
    except Exception as error:  # noqa: BLE001 - trimesh raises many types for bad files
        raise ObjectError(f"mesh file {str(path)!r} cannot be read: {error}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise ObjectError(f"mesh file {str(path)!r} holds no triangles; it needs a closed triangle mesh")
    return loaded


def check_solid(mesh: trimesh.Trimesh, what: str, repair: bool = False) -> trimesh.Trimesh:
    """Return a copy of `mesh` with outward normals, or raise `ObjectError` if it is empty, open or flat.

    With `repair`, small holes are filled and face winding is made consistent first
    (trimesh.repair); a mesh still open after that is refused all the same.
    """
    if len(mesh.faces) == 0:
        raise ObjectError(f"{what} holds no triangles; it needs a closed triangle mesh")
    if not np.all(np.isfinite(mesh.vertices)):
        raise ObjectError(f"{what} has non-finite vertex coordinates")
    mesh = mesh.copy()
    mesh.merge_vertices()
    mesh.remove_unreferenced_vertices()
    if repair and not mesh.is_watertight:
        mesh.update_faces(mesh.nondegenerate_faces())
        trimesh.repair.fill_holes(mesh)
        trimesh.repair.fix_winding(mesh)
    if not mesh.is_watertight:
        raise ObjectError(
            f"{what} is open (not watertight: {len(mesh.faces)} faces, some edges have only one face); "
            "close its holes, e.g. in Blender or with trimesh.repair.fill_holes"
        )
    with np.errstate(invalid="ignore", divide="ignore"):  # trimesh divides by a zero volume
        volume = float(mesh.volume)
    if volume < 0:
        mesh.invert()
        volume = -volume
    extents = mesh.extents
    if extents.max() <= 0 or volume <= 1e-9 * extents.max() ** 3:
        raise ObjectError(f"{what} is degenerate: its volume is {volume:.3g} m^3 for extents {extents.tolist()}")
    return mesh


def convex_pieces(mesh: trimesh.Trimesh, max_pieces: int = 16, threshold: float = 0.08, seed: int = 0) -> list[trimesh.Trimesh]:
    """Convex pieces covering `mesh`: its hull if it is convex, else a CoACD decomposition.

    threshold: CoACD's concavity threshold (0.05-0.1: coarse and quick); max_pieces caps the count.
    """
    hull = mesh.convex_hull
    if hull.volume <= mesh.volume * (1 + CONVEX_TOLERANCE):
        return [hull]
    import coacd

    coacd.set_log_level("error")
    pieces = coacd.run_coacd(
        coacd.Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces)),
        threshold=threshold,
        max_convex_hull=max_pieces,
        mcts_iterations=50,
        mcts_nodes=10,
        resolution=1000,
        preprocess_resolution=30,
        seed=seed,
    )
    hulls = [_snap_inside(trimesh.Trimesh(v, f).convex_hull, mesh) for v, f in pieces if len(v) >= 4]
    hulls = [h for h in hulls if h is not None and h.volume > 0]
    return hulls or [hull]


def _snap_inside(piece: trimesh.Trimesh, mesh: trimesh.Trimesh) -> trimesh.Trimesh | None:
    """The piece with its vertices outside `mesh` moved onto its surface, re-hulled.

    CoACD remeshes its input at a coarse resolution first, so its pieces stand a few
    millimetres proud of the real surface; a gripper placed against the real surface
    would then start inside the physics shape.
    """
    vertices = np.asarray(piece.vertices).copy()
    outside = ~mesh.contains(vertices)
    if outside.any():
        vertices[outside], _, _ = trimesh.proximity.closest_point(mesh, vertices[outside])
    try:
        return trimesh.Trimesh(vertices).convex_hull
    except Exception:  # noqa: BLE001 - qhull rejects a piece flattened to a sheet: drop it
        return None


def mesh_object(
    mesh: trimesh.Trimesh,
    target_size: float,
    density: float = 500.0,
    name: str = "mesh",
    max_pieces: int = 16,
    threshold: float = 0.08,
    mass: float | None = None,
    repair: bool = False,
) -> SimObject:
    """A `SimObject` from an in-memory mesh, scaled so its largest extent is `target_size` [m].

    density [kg/m^3] of the solid; or give `mass` [kg] and the density becomes mass / volume
    (an effective density, for meshes of hollow objects).
    """
    if not (np.isfinite(target_size) and target_size > 0):
        raise ObjectError(f"target_size must be a positive length [m], got {target_size!r}")
    if not (np.isfinite(density) and density > 0):
        raise ObjectError(f"density must be a positive number [kg/m^3], got {density!r}")
    mesh = check_solid(mesh, f"mesh {name!r}", repair)
    mesh.apply_scale(target_size / mesh.extents.max())
    mesh.apply_transform(recentre_transform(mesh))
    if mass is not None:
        if not (np.isfinite(mass) and mass > 0):
            raise ObjectError(f"mass must be a positive number [kg], got {mass!r}")
        density = mass / float(mesh.volume)
    pieces = convex_pieces(mesh, max_pieces=max_pieces, threshold=threshold)
    mass, com, inertia = mass_properties(mesh, density)
    return SimObject(
        name=name,
        family="mesh",
        mesh=mesh,
        parts=tuple(Primitive.convex(piece) for piece in pieces),
        convex_pieces=pieces,
        mass=mass,
        com=com,
        inertia=inertia,
        density=float(density),
    )


def load_mesh_object(
    path: str | Path,
    target_size: float,
    density: float = 500.0,
    name: str | None = None,
    max_pieces: int = 16,
    threshold: float = 0.08,
    mass: float | None = None,
    repair: bool = False,
) -> SimObject:
    """Read a closed mesh file and make it a `SimObject` whose largest extent is `target_size` [m].

    The file's z axis is taken as up. Name defaults to "mesh_<file stem>". `density` [kg/m^3],
    or `mass` [kg] to set the total mass instead; `repair` tries to close small holes first. Raises
    `ObjectError` for a missing or unreadable file, an empty, open (not watertight) or
    degenerate (zero-volume) mesh.
    """
    path = Path(path)
    mesh = _read_mesh(path)
    return mesh_object(mesh, target_size, density, name or f"mesh_{path.stem}", max_pieces, threshold, mass, repair)
