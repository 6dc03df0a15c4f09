"""Import a user mesh (OBJ, STL, PLY, GLB, GLTF, OFF) as a `SimObject`.

1. Read the file (a GLB/GLTF scene is flattened into one mesh) and refuse what holds no
   triangles or has non-finite coordinates: those cannot be repaired.
2. Scale it so its largest extent is `target_size` [m]. Everything after this works at
   the object's real size, so no tolerance depends on the file's unit (mm, cm, inch).
3. Repair it into a watertight solid (`sim_cell.objects.mesh_repair`: holes closed,
   overlapping shells united, open surfaces thickened), and record what was done in
   `SimObject.repairs`.
4. Move it into the object frame (bounding-box bottom centre at the origin, the file's
   z axis kept as up); mass from `density` or `mass`, at most `max_mass` (as for the
   procedural objects, an effective density: two arms must be able to lift it).
5. Physics (`collision`). Each closed piece of the repair (a shell of the file, closed,
   or a thickened surface) that is convex collides as its hull (exact: a teddy of convex
   hulls, a chair of boxes). A non-convex piece:
   - "cut" (default): is cut into convex pieces on an adaptive grid (`convex_cuts`), whose
     hulls stand at most a few mm proud of the true surface;
   - "sdf": collides as a MuJoCo mesh SDF (`<geom type="sdf">`): exact, but 3-10x slower
     per trial, and MuJoCo's default octree is coarse for thin walls;
   - "coacd": the whole solid is a CoACD decomposition (the import before: its hulls
     bridge concavities, so grasps on the true surface start inside them).
   `benchmarks/bench_mesh_physics.py` measures the three against procedural objects.
"""

from __future__ import annotations

from pathlib import Path

import coacd
import numpy as np
import trimesh

from sim_cell.errors import ObjectError
from sim_cell.objects.convex_cuts import convex_cuts
from sim_cell.objects.families import MAX_MASS
from sim_cell.objects.mesh_repair import RepairedMesh, repair_mesh
from sim_cell.objects.primitive import Primitive
from sim_cell.objects.sim_object import SimObject, mass_properties, recentre_transform

MESH_SUFFIXES = (".obj", ".stl", ".ply", ".glb", ".gltf", ".off")
COLLISIONS = ("cut", "sdf", "coacd")
CONVEX_TOLERANCE = 1e-3  # a piece within 0.1 % of its hull's volume collides as its hull
MAX_PARTS = 64  # more pieces than this collide as one SDF of the whole solid


def read_mesh(path: str | Path) -> trimesh.Trimesh:
    """The triangles of a mesh file, unprocessed (vertices as the file indexes them).

    Raises `ObjectError` for a missing file, a suffix not in `MESH_SUFFIXES`, an unreadable
    file, one without triangles, or one with NaN or infinite coordinates.
    """
    path = Path(path)
    if not path.is_file():
        raise ObjectError(f"mesh file {str(path)!r} does not exist")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ObjectError(
            f"mesh file {str(path)!r} has suffix {path.suffix!r}. Allowed suffixes: {list(MESH_SUFFIXES)}"
        )
    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as error:
        raise ObjectError(f"mesh file {str(path)!r} cannot be read: {error}") from None
    return _checked_triangles(loaded, f"mesh file {str(path)!r}")


def _checked_triangles(mesh: object, what: str) -> trimesh.Trimesh:
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ObjectError(f"{what} holds no triangles (empty, not a mesh format trimesh can read, or points only)")
    vertices = np.asarray(mesh.vertices, dtype=np.float64)
    bad = ~np.all(np.isfinite(vertices), axis=1)
    if bad.any():
        raise ObjectError(
            f"{what} has {int(bad.sum())} of {len(vertices)} vertices with NaN or infinite coordinates; the file is corrupt"
        )
    faces = np.asarray(mesh.faces, dtype=np.int64)
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise ObjectError(f"{what} has faces that index missing vertices; the file is corrupt")
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    extents = mesh.extents
    if extents.max() <= 0 or mesh.area <= 1e-12 * extents.max() ** 2:
        raise ObjectError(f"{what} is degenerate: its triangles span no area (extents {extents.tolist()})")
    return mesh


def _strict_solid(mesh: trimesh.Trimesh, what: str) -> RepairedMesh:
    """The mesh as it is, when it is a closed solid (no repair); else `ObjectError`."""
    mesh = mesh.copy()
    mesh.merge_vertices()
    if not mesh.is_watertight:
        raise ObjectError(
            f"{what} is open (not watertight: {len(mesh.faces)} faces, some edges have only one face); "
            "import it with repair=True to close or thicken it"
        )
    trimesh.repair.fix_normals(mesh)
    return RepairedMesh(mesh, (), (mesh,))


def _is_convex(piece: trimesh.Trimesh) -> bool:
    return bool(piece.convex_hull.volume <= piece.volume * (1 + CONVEX_TOLERANCE))


def physics_parts(pieces: tuple[trimesh.Trimesh, ...], mesh: trimesh.Trimesh, collision: str) -> list[Primitive]:
    """Physics parts of the repaired pieces: convex ones as hulls, the others cut ("cut") or as mesh SDFs ("sdf").

    More than `MAX_PARTS` pieces (a mesh of many small shells) are treated as one piece, `mesh`.
    """
    if len(pieces) > MAX_PARTS:
        pieces = (mesh,)
    parts = []
    for piece in pieces:
        if _is_convex(piece):
            parts.append(Primitive.convex(piece))
        elif collision == "sdf":
            parts.append(Primitive.sdf(piece))
        else:
            parts += [Primitive.convex(hull) for hull in convex_cuts(piece)]
    return parts


def convex_pieces(
    mesh: trimesh.Trimesh, max_pieces: int = 16, threshold: float = 0.08, seed: int = 0
) -> list[trimesh.Trimesh]:
    """Convex pieces covering `mesh`: its hull if it is convex, else a CoACD decomposition.

    threshold: CoACD's concavity threshold (0.05-0.1: coarse and quick); max_pieces caps the count.
    """
    hull = mesh.convex_hull
    if hull.volume <= mesh.volume * (1 + 0.01):
        return [hull]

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
    millimetres proud of the real surface (their hulls still bridge concavities).
    """
    vertices = np.asarray(piece.vertices).copy()
    outside = ~mesh.contains(vertices)
    if outside.any():
        vertices[outside], _, _ = trimesh.proximity.closest_point(mesh, vertices[outside])
    try:
        return trimesh.Trimesh(vertices).convex_hull
    except Exception:
        return None


def mesh_object(
    mesh: trimesh.Trimesh,
    target_size: float,
    density: float = 500.0,
    name: str = "mesh",
    mass: float | None = None,
    max_mass: float | None = MAX_MASS,
    repair: bool = True,
    collision: str = "cut",
    max_pieces: int = 16,
    threshold: float = 0.08,
) -> SimObject:
    """A `SimObject` from an in-memory mesh, scaled so its largest extent is `target_size` [m].

    density [kg/m^3] of the solid; or give `mass` [kg] and the density becomes mass / volume
    (an effective density, for meshes of hollow objects). Either way the mass is at most
    `max_mass` [kg] (None: no limit). `repair` (default) makes any mesh with triangles a solid
    (see the module doc); without it an open mesh is refused. `collision`: "cut", "sdf" or
    "coacd" (with `max_pieces` and concavity `threshold`), see the module doc.
    """
    if not (np.isfinite(target_size) and target_size > 0):
        raise ObjectError(f"target_size must be a positive length [m], got {target_size!r}")
    if not (np.isfinite(density) and density > 0):
        raise ObjectError(f"density must be a positive number [kg/m^3], got {density!r}")
    if mass is not None and not (np.isfinite(mass) and mass > 0):
        raise ObjectError(f"mass must be a positive number [kg], got {mass!r}")
    if collision not in COLLISIONS:
        raise ObjectError(f"collision {collision!r} is unknown. Allowed: {list(COLLISIONS)}")
    what = f"mesh {name!r}"
    mesh = _checked_triangles(mesh, what)
    mesh.apply_scale(target_size / mesh.extents.max())
    repaired = repair_mesh(mesh) if repair else _strict_solid(mesh, what)
    # Thickened walls grow the extent by a wall's thickness: scale back to the size asked for.
    rescale = np.diag([*[target_size / repaired.mesh.extents.max()] * 3, 1.0])
    T_object_mesh = recentre_transform(repaired.mesh.copy().apply_transform(rescale)) @ rescale
    solid = repaired.mesh.copy().apply_transform(T_object_mesh)
    pieces = tuple(piece.copy().apply_transform(T_object_mesh) for piece in repaired.pieces)
    with np.errstate(invalid="ignore", divide="ignore"):  # trimesh divides by a zero volume
        volume = float(solid.volume)
    if not volume > 1e-9 * target_size**3:
        raise ObjectError(f"{what} is degenerate: its volume is {volume:.3g} m^3 for extents {solid.extents.tolist()}")
    if mass is not None:
        density = mass / volume
    if max_mass is not None and density * volume > max_mass:
        density = max_mass / volume
    if collision == "coacd":
        parts = [Primitive.convex(piece) for piece in convex_pieces(solid, max_pieces=max_pieces, threshold=threshold)]
    else:
        parts = physics_parts(pieces, solid, collision)
    mass, com, inertia = mass_properties(solid, density)
    return SimObject(
        name=name,
        family="mesh",
        mesh=solid,
        parts=tuple(parts),
        convex_pieces=[part.to_mesh() for part in parts],
        mass=mass,
        com=com,
        inertia=inertia,
        density=float(density),
        repairs=repaired.repairs,
    )


def load_mesh_object(
    path: str | Path,
    target_size: float,
    density: float = 500.0,
    name: str | None = None,
    mass: float | None = None,
    max_mass: float | None = MAX_MASS,
    repair: bool = True,
    collision: str = "cut",
    max_pieces: int = 16,
    threshold: float = 0.08,
) -> SimObject:
    """Read a mesh file and make it a `SimObject` whose largest extent is `target_size` [m].

    The file's z axis is taken as up. Name defaults to "mesh_<file stem>"; the other
    arguments are `mesh_object`'s. Raises `ObjectError` for a missing or unreadable file,
    one without triangles or with non-finite coordinates (see `read_mesh`), and, without
    `repair`, an open one; `SimObject.repairs` says what the repair did.
    """
    path = Path(path)
    mesh = read_mesh(path)
    return mesh_object(
        mesh,
        target_size,
        density,
        name or f"mesh_{path.stem}",
        mass,
        max_mass,
        repair,
        collision,
        max_pieces,
        threshold,
    )
