"""A set of meshes like the ones users bring, made from code (no mesh data is committed).

Each entry mimics one way real scan/CAD meshes break the assumptions of a clean solid:
open surfaces (a crate with its top face missing, a scan without its bottom, small
holes), several overlapping shells (a chair of separate boxes, a teddy of overlapping
convex hulls), thin or flat parts (a tray with 6 mm walls, a zero-thickness picture
frame), concave handles (a mug-like pail, a basket, a bowl), in every length unit
(m, cm, mm, inch) and every format the import reads (OBJ, STL, PLY, GLB, OFF). Sizes
are those of the project's large objects (0.4-1.0 m). A few deliberately broken files
(empty, garbage bytes, NaN vertices, points without faces) show that a folder import
skips them with a reason.

`write_user_meshes(out)` writes them all; `benchmarks/make_user_meshes.py` is its CLI.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

import numpy as np
import trimesh

UNIT_PER_METRE = {"m": 1.0, "cm": 100.0, "mm": 1000.0, "inch": 1.0 / 0.0254}


class UserMesh(NamedTuple):
    """One user-like mesh: file `name`.`fmt`, coordinates in `unit`, and what it mimics."""

    name: str
    fmt: str
    unit: str
    what: str
    build: Callable[[], list[trimesh.Trimesh]]  # its shells [m], z up


# -- shapes -------------------------------------------------------------------------------


def _box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> trimesh.Trimesh:
    lo_, hi_ = np.asarray(lo, float), np.asarray(hi, float)
    return trimesh.creation.box(
        extents=hi_ - lo_, transform=trimesh.transformations.translation_matrix((lo_ + hi_) / 2)
    )


def _ellipsoid(
    centre: tuple[float, float, float], radii: tuple[float, float, float], tilt_y: float = 0.0
) -> trimesh.Trimesh:
    """The convex hull of an icosphere scaled to `radii` [m], tilted about y by `tilt_y` [rad]."""
    sphere = trimesh.creation.icosphere(subdivisions=2)
    sphere.apply_scale(radii)
    sphere.apply_transform(trimesh.transformations.rotation_matrix(tilt_y, (0, 1, 0)))
    sphere.apply_translation(centre)
    return sphere.convex_hull


def _tube(path: np.ndarray, radius: float, sections: int = 16) -> trimesh.Trimesh:
    """A closed round tube of `radius` [m] along the polyline `path` (K, 3), capped at both ends."""
    path = np.asarray(path, dtype=np.float64)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    helper = np.array([0.0, 0.0, 1.0]) if abs(tangents[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    normal = np.cross(tangents[0], helper)
    rings = []
    angles = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    for point, tangent in zip(path, tangents):
        normal = normal - tangent * np.dot(normal, tangent)  # parallel transport: no twist
        normal /= np.linalg.norm(normal)
        binormal = np.cross(tangent, normal)
        rings.append(point + radius * (np.cos(angles)[:, None] * normal + np.sin(angles)[:, None] * binormal))
    k = len(path)
    vertices = np.concatenate([np.concatenate(rings), path[[0, -1]]])
    faces = []
    for i in range(k - 1):
        for j in range(sections):
            a, b = i * sections + j, i * sections + (j + 1) % sections
            faces += [[a, b, b + sections], [a, b + sections, a + sections]]
    start, end = k * sections, k * sections + 1
    for j in range(sections):
        faces.append([start, (j + 1) % sections, j])
        faces.append([end, (k - 1) * sections + j, (k - 1) * sections + (j + 1) % sections])
    tube = trimesh.Trimesh(vertices, np.asarray(faces))
    if tube.volume < 0:
        tube.invert()
    return tube


def _arc(start: np.ndarray, end: np.ndarray, bulge: np.ndarray, n: int = 24) -> np.ndarray:
    """(n, 3) points from `start` to `end` bowed by the vector `bulge` [m] at the middle."""
    s = np.linspace(0.0, 1.0, n)[:, None]
    return (
        (1 - s) * np.asarray(start, float) + s * np.asarray(end, float) + np.sin(np.pi * s) * np.asarray(bulge, float)
    )


def _revolve(profile: list[tuple[float, float]], sections: int = 64) -> trimesh.Trimesh:
    """A closed solid of revolution about z from a (radius, z) profile [m] that starts and ends on the axis."""
    solid = trimesh.creation.revolve(np.asarray(profile, dtype=np.float64), sections=sections)
    solid.merge_vertices()
    if solid.volume < 0:
        solid.invert()
    return solid


# -- the meshes ---------------------------------------------------------------------------


def crate_open_top(size: tuple[float, float, float] = (0.6, 0.4, 0.35)) -> list[trimesh.Trimesh]:
    """A crate (default 0.6 x 0.4 x 0.35 m) modelled as five single-sided faces (its top face removed)."""
    x, y, z = size
    box = _box((-x / 2, -y / 2, 0.0), (x / 2, y / 2, z))
    box.update_faces(box.face_normals[:, 2] < 0.5)
    box.remove_unreferenced_vertices()
    return [box.subdivide_to_size(0.04)]


def _lumpy_blob(radii: tuple[float, float, float], seed: int) -> trimesh.Trimesh:
    """A closed, non-convex lumpy blob (a scanned toy or rock), bottom at z = 0."""
    rng = np.random.default_rng(seed)
    blob = trimesh.creation.icosphere(subdivisions=4)
    unit = blob.vertices.copy()
    bumps = np.ones(len(unit))
    for _ in range(5):
        direction = rng.normal(size=3)
        direction /= np.linalg.norm(direction)
        bumps += 0.12 * np.exp(-8.0 * (1.0 - unit @ direction))  # bumps and saddles between them
    blob.vertices = unit * bumps[:, None] * np.asarray(radii)
    blob.apply_translation((0.0, 0.0, -blob.bounds[0, 2]))
    return blob


def _cut_holes(mesh: trimesh.Trimesh, centres: np.ndarray, radius: float) -> trimesh.Trimesh:
    near = np.zeros(len(mesh.faces), dtype=bool)
    for centre in centres:
        near |= np.linalg.norm(mesh.triangles_center - centre, axis=1) < radius
    mesh.update_faces(~near)
    mesh.remove_unreferenced_vertices()
    return mesh


def scan_missing_bottom(
    radii: tuple[float, float, float] = (0.3, 0.065, 0.055), seed: int = 3
) -> list[trimesh.Trimesh]:
    """A lumpy log (default 0.6 m) scanned where it lay: its underside never seen, plus two small holes."""
    blob = _lumpy_blob(radii, seed=seed)
    height = blob.extents[2]
    blob.update_faces(blob.triangles_center[:, 2] > 0.05 * height)
    blob.remove_unreferenced_vertices()
    top = blob.vertices[np.argsort(blob.vertices[:, 2])[-200:]]
    return [_cut_holes(blob, top[[0, 120]], 0.025)]


def blob_with_holes(
    radii: tuple[float, float, float] = (0.25, 0.07, 0.06), seed: int = 7, hole_seed: int = 11
) -> list[trimesh.Trimesh]:
    """A lumpy bolster scan (default 0.5 m) with four small holes (3-5 cm) where the scanner saw nothing."""
    blob = _lumpy_blob(radii, seed=seed)
    rng = np.random.default_rng(hole_seed)
    centres = blob.vertices[rng.choice(len(blob.vertices), size=4, replace=False)]
    return [_cut_holes(blob, centres, 0.02)]


def chair_of_boxes(half_width: float = 0.23, seat_z: float = 0.45, height: float = 0.9) -> list[trimesh.Trimesh]:
    """A chair (default 0.46 m wide, 0.9 m tall) of seven separate boxes that overlap where they
    join (no boolean union): seat, four 4 cm legs, two back posts and a back rest."""
    w, leg = half_width, half_width - 0.03
    seat = _box((-w, -w, seat_z - 0.02), (w, w, seat_z + 0.02))
    legs = [_box((x - 0.02, y - 0.02, 0.0), (x + 0.02, y + 0.02, seat_z)) for x in (-leg, leg) for y in (-leg, leg)]
    posts = [_box((x - 0.02, leg - 0.02, seat_z - 0.01), (x + 0.02, leg + 0.02, height)) for x in (-leg, leg)]
    back = _box((-w, leg - 0.015, seat_z + 0.17), (w, leg + 0.015, height - 0.04))
    return [seat, *legs, *posts, back]


def teddy_of_hulls(stretch: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> list[trimesh.Trimesh]:
    """A teddy (0.7 m tall unstretched) of ten overlapping convex hulls (body, head, snout, ears,
    arms, legs, tail), its parts' centres and radii scaled by `stretch` along x, y, z."""
    scale = np.asarray(stretch, dtype=np.float64)
    return [hull.apply_scale(scale) for hull in _teddy_parts()]


def _teddy_parts() -> list[trimesh.Trimesh]:
    return [
        _ellipsoid((0.0, 0.0, 0.27), (0.17, 0.14, 0.21)),
        _ellipsoid((0.0, 0.0, 0.56), (0.13, 0.12, 0.12)),
        _ellipsoid((0.0, -0.11, 0.53), (0.055, 0.045, 0.045)),
        _ellipsoid((-0.095, 0.0, 0.67), (0.045, 0.025, 0.045)),
        _ellipsoid((0.095, 0.0, 0.67), (0.045, 0.025, 0.045)),
        _ellipsoid((-0.19, -0.02, 0.32), (0.055, 0.055, 0.13), tilt_y=0.5),
        _ellipsoid((0.19, -0.02, 0.32), (0.055, 0.055, 0.13), tilt_y=-0.5),
        _ellipsoid((-0.09, -0.06, 0.07), (0.07, 0.1, 0.07)),
        _ellipsoid((0.09, -0.06, 0.07), (0.07, 0.1, 0.07)),
        _ellipsoid((0.0, 0.12, 0.16), (0.05, 0.04, 0.05)),  # a tail
    ]


def tray_thin(size: tuple[float, float, float] = (0.6, 0.4, 0.06), wall: float = 0.006) -> list[trimesh.Trimesh]:
    """A tray (default 0.6 x 0.4 x 0.06 m) with thin (default 6 mm) floor and walls: one closed but thin solid."""
    x, y, h = size[0] / 2, size[1] / 2, size[2]
    t = wall
    parts = [
        _box((-x, -y, 0.0), (x, y, t)),
        _box((-x, -y, 0.0), (-x + t, y, h)),
        _box((x - t, -y, 0.0), (x, y, h)),
        _box((-x, -y, 0.0), (x, -y + t, h)),
        _box((-x, y - t, 0.0), (x, y, h)),
    ]
    return [trimesh.boolean.union(parts, engine="manifold")]


def frame_flat(size: tuple[float, float] = (0.7, 0.5), border: float = 0.08) -> list[trimesh.Trimesh]:
    """A picture frame (default 0.7 x 0.5 m, 8 cm border) drawn as one flat, zero-thickness sheet with a window."""
    corners = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    half = np.asarray(size, dtype=np.float64) / 2
    outer, inner = corners * half, corners * (half - border)
    vertices = np.column_stack([np.concatenate([outer, inner]), np.zeros(8)])
    faces = []
    for i in range(4):
        j = (i + 1) % 4
        faces += [[i, j, 4 + j], [i, 4 + j, 4 + i]]
    sheet = trimesh.Trimesh(vertices, np.asarray(faces))
    return [sheet.subdivide_to_size(0.05)]


def pail_with_handle(
    r_bottom: float = 0.15, r_top: float = 0.19, height: float = 0.4, wall: float = 0.012
) -> list[trimesh.Trimesh]:
    """A mug-like pail (default 0.4 m tall, 0.38 m rim): tapered walls and a C-shaped side handle (a second shell)."""
    pail = _revolve([(0.0, 0.0), (r_bottom, 0.0), (r_top, height), (r_top - wall, height),
                     (r_bottom - wall, wall), (0.0, wall)])  # fmt: skip

    def wall_middle(z: float) -> float:
        return r_bottom + (r_top - r_bottom) * z / height - wall / 2

    z_low, z_high = 0.25 * height, 0.8 * height
    start, end = np.array([wall_middle(z_low), 0.0, z_low]), np.array([wall_middle(z_high), 0.0, z_high])
    handle = _tube(_arc(start, end, (0.09, 0.0, 0.0)), 0.014)
    return [pail, handle]


def basket_with_handles(
    size: tuple[float, float, float] = (0.52, 0.36, 0.28), wall: float = 0.015
) -> list[trimesh.Trimesh]:
    """A basket (default 0.52 x 0.36 x 0.28 m): floor and four walls as overlapping boxes, and two
    loop handles on its ends."""
    x, y, h, t = size[0] / 2, size[1] / 2, size[2], wall
    walls = [
        _box((-x, -y, 0.0), (x, y, t)),
        _box((-x, -y, 0.0), (-x + t, y, h)),
        _box((x - t, -y, 0.0), (x, y, h)),
        _box((-x, -y, 0.0), (x, -y + t, h)),
        _box((-x, y - t, 0.0), (x, y, h)),
    ]
    handles = [
        _tube(
            _arc((side * (x - t / 2), -0.07, h - 0.04), (side * (x - t / 2), 0.07, h - 0.04), (side * 0.06, 0.0, 0.0)),
            0.012,
        )
        for side in (-1.0, 1.0)
    ]
    return walls + handles


def bowl(foot: float = 0.1, flare: float = 0.15, depth: float = 0.17, wall: float = 0.015) -> list[trimesh.Trimesh]:
    """A bowl (default 0.5 m wide, 0.17 m deep, 15 mm walls): a flat foot of radius `foot`, the
    wall curving out by `flare` [m]."""
    angles = np.linspace(0.0, np.pi / 2, 16)
    outer = [(foot + flare * np.sin(a), depth * (1 - np.cos(a))) for a in angles]
    inner = [(foot - wall + flare * np.sin(a), wall + (depth - wall) * (1 - np.cos(a))) for a in angles[::-1]]
    return [_revolve([(0.0, 0.0), *outer, *inner, (0.0, wall)])]


USER_MESHES: tuple[UserMesh, ...] = (
    UserMesh(
        "crate_open_top", "obj", "mm", "open surface: a crate of five single-sided faces, top removed", crate_open_top
    ),
    UserMesh(
        "scan_missing_bottom",
        "stl",
        "cm",
        "open scan: no underside, two small holes; STL triangle soup",
        scan_missing_bottom,
    ),
    UserMesh("blob_with_holes", "ply", "mm", "scan with four small holes", blob_with_holes),
    UserMesh("chair_of_boxes", "glb", "m", "several shells: seven overlapping boxes, one node each", chair_of_boxes),
    UserMesh("teddy_of_hulls", "ply", "inch", "several shells: ten overlapping convex hulls", teddy_of_hulls),
    UserMesh("tray_thin", "off", "cm", "thin part: 6 mm floor and walls", tray_thin),
    UserMesh("frame_flat", "stl", "inch", "flat sheet: zero thickness, a window in it", frame_flat),
    UserMesh(
        "pail_with_handle", "obj", "cm", "concave handle: a mug-like pail, handle as a second shell", pail_with_handle
    ),
    UserMesh(
        "basket_with_handles",
        "glb",
        "mm",
        "concave handles: overlapping wall boxes and two loop handles",
        basket_with_handles,
    ),
    UserMesh("bowl", "off", "m", "concave: a bowl", bowl),
)


# -- files --------------------------------------------------------------------------------


def write_shells(shells: list[trimesh.Trimesh], path: Path, fmt: str, unit: str) -> None:
    """Write `shells` [m] to `path` as format `fmt` with coordinates in `unit` (a key of `UNIT_PER_METRE`)."""
    scaled = [shell.copy() for shell in shells]
    for shell in scaled:
        shell.apply_scale(UNIT_PER_METRE[unit])
    if fmt == "glb":  # one scene node per shell, as CAD exports write them
        scene = trimesh.Scene()
        for i, shell in enumerate(scaled):
            scene.add_geometry(shell, node_name=f"part_{i}", geom_name=f"part_{i}")
        path.write_bytes(scene.export(file_type="glb"))
    else:
        trimesh.util.concatenate(scaled).export(path, file_type=fmt)


def broken_files() -> dict[str, bytes]:
    """Deliberately broken files (name -> content): a folder import must skip each with a reason."""
    garbage = np.random.default_rng(0).integers(0, 256, size=4096, dtype=np.uint8).tobytes()
    nan_off = "OFF\n4 4 0\nnan 0 0\n1 nan 0\n0 1 nan\nnan nan nan\n3 0 1 2\n3 0 3 1\n3 0 2 3\n3 1 3 2\n"
    points = (
        "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    )
    points += "0 0 0\n1 0 0\n0 1 0\n0 0 1\n"
    return {
        "broken_empty.obj": b"",
        "broken_garbage.stl": b"solid garbage\n" + garbage,
        "broken_nan_vertices.off": nan_off.encode(),
        "broken_points_only.ply": points.encode(),
    }


def write_user_meshes(out: str | Path, broken: bool = True) -> list[Path]:
    """Write every `USER_MESHES` entry (in its unit and format) and, with `broken`, the broken files.

    Returns the written paths, sorted by name.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    for entry in USER_MESHES:
        path = out / f"{entry.name}.{entry.fmt}"
        write_shells(entry.build(), path, entry.fmt, entry.unit)
        written.append(path)
    if broken:
        for name, content in broken_files().items():
            (out / name).write_bytes(content)
            written.append(out / name)
    return sorted(written)
