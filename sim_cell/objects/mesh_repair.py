"""Make a user mesh a watertight solid, and say what was done.

Meshes users bring are seldom clean solids: scans have holes and no underside, CAD parts
are single-sided faces or several overlapping shells, STL files are triangle soups. The
repair works on the mesh already scaled to its target size [m], so every tolerance below
is a length at the object's real size and does not depend on the file's unit:

1. weld: merge duplicate vertices (1 um), drop duplicate and zero-area triangles;
2. split into shells (connected surfaces); drop specks smaller than `MIN_SHELL` of the size;
3. per shell: make the winding consistent; close each hole that is small (up to
   `SMALL_HOLE` of the size across) or lies at the bottom (a scan's unseen underside);
4. a shell still open (a crate's missing top, a single-sided sheet), non-manifold or flat
   is a surface, not a solid: it is thickened into walls of `SHEET_THICKNESS`
   (`sheet_thickening`, marching cubes, simplified within `REMESH_TOLERANCE`);
5. all solids (closed shells and thickened surfaces) are united with manifold3d, so
   overlapping pieces (a teddy of convex hulls, a chair of boxes) become one solid.

Nothing is refused here: any mesh with triangles of some area becomes a solid. The
caller refuses what has no triangles or non-finite coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import manifold3d
import numpy as np
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from sim_cell.errors import ObjectError
from sim_cell.objects.mesh_holes import boundary_loops, fill_loops, loop_diameter
from sim_cell.objects.sheet_thickening import _distance_scene, _distances, thicken

WELD_DIGITS = 6  # vertices closer than 1e-6 m are welded
MIN_SHELL = 0.01  # shells smaller than this fraction of the object's size are dropped
SMALL_HOLE = 0.25  # holes up to this fraction of the object's size across are closed
BOTTOM_BAND = 0.1  # a hole within this fraction of the height above the bottom is an unseen underside
FLAT_THICKNESS = 0.001  # [m] a closed shell thinner than this on average (2 volume / area) is a sheet
SHEET_THICKNESS = 0.015  # [m] walls made from open surfaces (the procedural containers' thinnest)
REMESH_PITCH = 0.003  # [m] marching-cubes grid of a thickened surface
REMESH_TOLERANCE = 0.0005  # [m] simplification of the thickened surface


@dataclass(frozen=True)
class RepairedMesh:
    """A watertight solid [m] with outward normals, what made it, and the solids it is the union of.

    mesh: the solid (one manifold surface, possibly several bodies).
    repairs: what was done, in order (empty: the mesh was a clean solid).
    pieces: the closed solids (shells as the file had them, closed, or thickened surfaces)
        whose union is `mesh`; they may overlap. Physics collides them one by one.
    """

    mesh: trimesh.Trimesh
    repairs: tuple[str, ...]
    pieces: tuple[trimesh.Trimesh, ...]


def _weld(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """A copy with vertices closer than 1 um merged and duplicate or zero-area triangles dropped."""
    mesh = trimesh.Trimesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64), process=False)
    mesh.merge_vertices(digits_vertex=WELD_DIGITS)
    mesh.update_faces(mesh.unique_faces())
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-9))
    mesh.remove_unreferenced_vertices()
    return mesh


def _is_bottom(loop_points: np.ndarray, z_min: float, height: float) -> bool:
    return bool(loop_points[:, 2].max() <= z_min + BOTTOM_BAND * max(height, 1e-9))


def _close_holes(
    shell: trimesh.Trimesh, size: float, z_min: float, height: float
) -> tuple[trimesh.Trimesh, list[float], int]:
    """(shell with its closable holes closed, their widths [m], how many holes stay open (-1: not simple))."""
    loops = boundary_loops(shell)
    if loops is None:
        return shell, [], -1
    closable = [
        loop for loop in loops
        if loop_diameter(shell, loop) <= SMALL_HOLE * size or _is_bottom(shell.vertices[loop], z_min, height)
    ]  # fmt: skip
    if not closable:
        return shell, [], len(loops)
    return fill_loops(shell, closable), [loop_diameter(shell, loop) for loop in closable], len(loops) - len(closable)


def _to_manifold(mesh: trimesh.Trimesh):
    solid = manifold3d.Manifold(
        manifold3d.Mesh64(
            vert_properties=np.array(mesh.vertices, dtype=np.float64, order="C"),  # a writable copy
            tri_verts=np.array(mesh.faces, dtype=np.uint64, order="C"),
        )
    )
    return solid if solid.status() == manifold3d.Error.NoError and not solid.is_empty() else None


def _from_manifold(solid) -> trimesh.Trimesh:
    out = solid.to_mesh64()
    # process=False: welding float-close vertices could pinch the manifold surface
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts, np.int64), process=False)


def _solid_shell(shell: trimesh.Trimesh):
    """The shell as a manifold3d solid, or None when it is open, non-manifold or flat."""
    if not shell.is_watertight:
        return None
    shell = shell.copy()
    with np.errstate(invalid="ignore", divide="ignore"):  # a flat shell's volume is 0: trimesh divides by it
        trimesh.repair.fix_winding(shell)
        trimesh.repair.fix_normals(shell)
        if not shell.is_winding_consistent or shell.volume <= 0:
            return None
        if 2 * shell.volume / shell.area < FLAT_THICKNESS:
            return None
    return _to_manifold(shell)


def _thicken_sheets(sheets: list[trimesh.Trimesh], notes: list[str]):
    surface = trimesh.util.concatenate(sheets)
    half = SHEET_THICKNESS / 2
    solid = _to_manifold(thicken(surface, half, REMESH_PITCH))
    if solid is None:
        raise ObjectError("thickening its open surfaces gave no manifold solid")
    solid = solid.simplify(REMESH_TOLERANCE)
    points, _ = trimesh.sample.sample_surface(_from_manifold(solid), 20000, seed=0)
    deviation = np.abs(_distances(_distance_scene(surface), points) - half)
    notes.append(
        f"thickened {len(sheets)} open surface{'s' * (len(sheets) > 1)} into {SHEET_THICKNESS * 1000:.0f} mm walls "
        f"(marching cubes at {REMESH_PITCH * 1000:.0f} mm; surface within {np.percentile(deviation, 99) * 1000:.1f} mm "
        f"of the offset for 99% of it, {deviation.max() * 1000:.1f} mm at most)"
    )
    return solid


def _authored_parts(mesh: trimesh.Trimesh) -> list[trimesh.Trimesh]:
    """The mesh's parts as its file connects them (faces sharing vertex indices), unwelded."""
    faces = np.asarray(mesh.faces, dtype=np.int64)
    n = len(mesh.vertices)
    rows = np.repeat(faces[:, 0], 2)
    cols = faces[:, 1:].reshape(-1)
    _, labels = connected_components(coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n)), directed=False)
    face_label = labels[faces[:, 0]]
    return [
        trimesh.Trimesh(mesh.vertices, faces[face_label == label], process=False) for label in np.unique(face_label)
    ]


def _shell_solids(shells: list[trimesh.Trimesh], size: float, z_min: float, height: float, holes: list[float]):
    """(solids, open shells) of welded shells: each with its closable holes closed (widths into `holes`)."""
    solids, open_shells = [], []
    for shell in shells:
        trimesh.repair.fix_winding(shell)
        closed, widths, still_open = _close_holes(shell, size, z_min, height)
        solid = _solid_shell(closed) if still_open == 0 else None
        if solid is None:  # a surface: thickened as it is (a flat frame keeps its window)
            open_shells.append(shell)
        else:
            solids.append(solid)
            holes.extend(widths)
    return solids, open_shells


def repair_mesh(mesh: trimesh.Trimesh) -> RepairedMesh:
    """A watertight solid made from `mesh` (already at its real size [m], z up), and what was done.

    Parts the file connects (shared vertex indices) are repaired on their own first, so
    shells that merely touch (a chair's boxes sharing corners) are not welded into a
    non-manifold tangle; what stays open (seams, triangle soups) is welded together and
    split into shells again. Raises `ObjectError` only when no solid can be made.
    """
    notes: list[str] = []
    mesh = trimesh.Trimesh(np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64), process=False)
    mesh.update_faces(mesh.nondegenerate_faces(height=1e-9))
    if len(mesh.faces) == 0:
        raise ObjectError("none of its triangles has any area")
    size = float(mesh.extents.max())
    z_min, height = float(mesh.bounds[0, 2]), float(mesh.extents[2])
    holes: list[float] = []
    solids, open_parts = [], []
    parts = _authored_parts(mesh)
    if len(parts) > len(mesh.faces) / 4:  # a triangle soup (STL): nothing to keep apart
        parts, open_parts = [], [mesh]
    for part in parts:
        part = _weld(part)
        solid = _solid_shell(part) if len(part.faces) >= 4 else None
        (solids if solid is not None else open_parts).append(solid if solid is not None else part)
    sheets = []
    if open_parts:  # seams and soups: weld what is open across parts, then split again
        welded = _weld(trimesh.util.concatenate(open_parts))
        shells = welded.split(only_watertight=False, repair=False)  # trimesh would fill quads itself
        kept = [shell for shell in shells if shell.extents.max() >= MIN_SHELL * size]
        if len(kept) < len(shells):
            notes.append(f"dropped {len(shells) - len(kept)} specks smaller than {MIN_SHELL * size * 1000:.0f} mm")
        more_solids, sheets = _shell_solids(kept, size, z_min, height, holes)
        solids += more_solids
    if holes:
        notes.append(f"closed {len(holes)} hole{'s' * (len(holes) > 1)} (up to {max(holes) * 1000:.0f} mm across)")
    if sheets:
        solids.append(_thicken_sheets(sheets, notes))
    pieces = tuple(_from_manifold(solid) for solid in solids)
    if len(solids) == 1:
        result = solids[0]
    else:
        result = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add)
        notes.append(f"united {len(solids)} shells (overlapping or apart) into one solid (manifold3d)")
    repaired = _from_manifold(result)
    if repaired.body_count > 1:
        notes.append(f"{repaired.body_count} separate bodies kept together as one rigid object")
    if not (repaired.is_watertight and repaired.volume > 0):
        raise ObjectError("the repair gave no watertight solid")
    return RepairedMesh(repaired, tuple(notes), pieces)
