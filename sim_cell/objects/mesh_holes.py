"""Holes of an open triangle mesh: its boundary loops, and closing a loop with a fan of triangles.

A boundary edge belongs to one face only; following the boundary edges vertex to vertex
gives closed loops, one per hole. A loop is closed by a fan of triangles from a new vertex
at its centroid, wound against the loop's faces so the winding stays consistent.
"""

from __future__ import annotations

import numpy as np
import trimesh


def boundary_loops(mesh: trimesh.Trimesh) -> list[np.ndarray] | None:
    """The boundary loops of `mesh` (consistently wound) as vertex index cycles, in face order.

    Each loop (K,) lists vertices a0, a1, ... such that every directed edge a_i -> a_i+1 is
    an edge of exactly one face. Returns [] for a closed mesh, None when the boundary is
    not a set of simple loops (a vertex where two holes meet, an edge of three faces).
    """
    faces = np.asarray(mesh.faces, dtype=np.int64)
    directed = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])  # (3F, 2)
    undirected = np.sort(directed, axis=1)
    _, inverse, counts = np.unique(undirected, axis=0, return_inverse=True, return_counts=True)
    if counts.max(initial=0) > 2:
        return None
    boundary = directed[counts[inverse.reshape(-1)] == 1]
    if len(boundary) == 0:
        return []
    successor: dict[int, int] = {}
    for a, b in boundary:
        if int(a) in successor:
            return None
        successor[int(a)] = int(b)
    loops, seen = [], set()
    for start in successor:
        if start in seen:
            continue
        loop, vertex = [], start
        while vertex not in seen:
            seen.add(vertex)
            loop.append(vertex)
            vertex = successor.get(vertex, -1)
            if vertex < 0:
                return None
        if vertex != start:
            return None
        loops.append(np.asarray(loop, dtype=np.int64))
    return loops


def loop_diameter(mesh: trimesh.Trimesh, loop: np.ndarray) -> float:
    """Largest bounding-box extent of a loop's vertices [mesh units]."""
    points = np.asarray(mesh.vertices)[loop]
    return float((points.max(axis=0) - points.min(axis=0)).max())


def fill_loops(mesh: trimesh.Trimesh, loops: list[np.ndarray]) -> trimesh.Trimesh:
    """A copy of `mesh` with each loop (from `boundary_loops`) closed by a fan from its centroid."""
    vertices = [np.asarray(mesh.vertices, dtype=np.float64)]
    faces = [np.asarray(mesh.faces, dtype=np.int64)]
    n = len(vertices[0])
    for loop in loops:
        centre = n
        vertices.append(vertices[0][loop].mean(axis=0, keepdims=True))
        n += 1
        # The loop's faces hold a -> b; the patch holds b -> a: consistent winding.
        faces.append(np.column_stack([np.roll(loop, -1), loop, np.full(len(loop), centre)]))
    return trimesh.Trimesh(np.concatenate(vertices), np.concatenate(faces), process=False)
