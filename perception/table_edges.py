"""The table top's known rectangle in one camera's depth image: its edges pin slide and yaw.

Two cameras facing each other across the table share mostly horizontal surfaces (the
table, an object's top), which pin tilt and height but not the in-plane slide (x, y) and
yaw. The table top is a calibration object of known size and place (cell convention:
centred on the origin, axis-aligned, top at z = 0): each default camera sees its far edge
and both side edges, which pin x, y and yaw of that camera's extrinsic.

Boundary model. A time-of-flight camera invalidates mixed pixels at a depth jump (the
Azure Kinect does; `sim_cell`'s noise model drops every pixel with a jump in its 3 x 3
neighbourhood), so the last valid table pixel lies `invalid_radius` pixels plus a fraction
of a pixel inside the true edge. Perception drops mixed pixels itself
(`perception.mixed_pixels`), which makes that 2 pixels for a sensor that drops or mixes
edge pixels (the Kinect, flying pixels) and 1 for one that does neither; which of the two
the sensor is is read from its own image (`_sensor_loses_edge_pixels`), not assumed. For a pixel grid against a straight edge whose image
normal is (n_u, n_v) that distance is uniform on (D0, D0 + max|n|], D0 = r (|n_u| + |n_v|),
so each boundary pixel is expected D0 + max|n| / 2 pixels inside; the fit converts that to
metres on the table through the camera's projection at the pixel. A boundary point is its
pixel ray cut with the fitted table plane, so range noise does not enter, only the plane.

A boundary pixel counts only where the table really ends there: the pixels just beyond
are neither table nor in front of it, and the first valid pixel further out is not an
occluder (an object overhanging the table, seen across the band of pixels the sensor
drops at its silhouette, ends the visible table where the table does not end).

Uncertainty (`TableEdgeFit.std`): the points' noise, and the fitted plane's local height
error (`plane_height_std`, a depth camera's smooth systematic error): a plane a little
too high slides a boundary point along its ray by the cotangent of the ray's elevation,
about 2 at the default cameras' far edge, the same for every point of an edge.

Limit: an edge that runs exactly along a pixel row (the far edge of a camera without roll)
puts every boundary pixel at the same sub-pixel distance, so its position is known only to
about +-0.5 pixel (+-5.6 mm at the default cameras' far edge, 2.1 m away at 26 deg).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from perception.backproject import pixel_rays, project
from perception.frame import Frame
from perception.mixed_pixels import drop_mixed_pixels
from perception.table_plane import TablePlane

EDGE_NAMES = ("x_min", "x_max", "y_min", "y_max")
_OUTWARD = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])  # (4, 2) edge normals, out of the table
_NORMAL_AXIS = np.array([0, 0, 1, 1])  # which cell axis each edge's normal runs along
_STEPS = np.array([[-1, 0], [1, 0], [0, -1], [0, 1]])  # (row, col) 4-neighbour steps
FLOOR_DEPTH = 0.1  # [m] below the table plane: the floor beyond an edge


class TableRectangle(NamedTuple):
    """The table top: `size_x` by `size_y` [m], centred on the cell origin, axis-aligned, at z = 0."""

    size_x: float
    size_y: float

    def half_sizes(self) -> np.ndarray:
        """(4,) distance of each edge line (`EDGE_NAMES` order) from the centre [m]."""
        return np.array([self.size_x, self.size_x, self.size_y, self.size_y]) / 2.0


@dataclass(frozen=True)
class TableEdgeOptions:
    """Tuning of `fit_table_edges`; lengths in [m], angles in [rad]."""

    table_threshold: float = 0.025  # a pixel within this of the table plane is table
    invalid_radius: float | None = None  # pixels lost on the table's side of its edge; None: from the sensor's image
    lossy_radius: float = 2.0  # a sensor that drops or mixes edge pixels (the Kinect), after `perception.mixed_pixels`
    clean_radius: float = 1.0  # a sensor without mixed pixels, after `perception.mixed_pixels`
    bands: tuple[float, ...] = (0.10, 0.05, 0.03, 0.015, 0.01, 0.01)  # per iteration: max distance to an edge
    outward_steps: int = 4  # pixels beyond a boundary pixel that must not be table (holes) nor in front (occluders)
    occluder_steps: int = 16  # how far beyond it the first valid pixel must not be an occluder (or the table)
    min_points: int = 25  # boundary points in all, fewer: not visible
    max_rmse: float = 0.006  # a fit worse than this is refused
    max_std: float = 0.001  # a motion pinned worse than this [m] keeps the calibration
    rotation_length: float = 0.3  # a rotation counts as motion at this lever arm, for `max_std`
    point_noise: float = 0.002  # floor of the per-point std used for `max_std`
    # the fitted plane's local height error: a Kinect's systematic depth error (a few mm,
    # smooth across the image) tilts and lifts a plane fitted to one camera's view of the
    # table; a boundary point is its ray cut with that plane, so at the far edge, seen 26 deg
    # above grazing, it slides twice that along the table
    plane_height_std: float = 0.002


class TableEdgeFit(NamedTuple):
    """One camera's in-plane fit of the table rectangle.

    status: "fitted" (x, y and yaw pinned), "partial" (some pinned; the rest keep the
    calibration), "not_visible" (too few edge points: the correction is the identity),
    "poor_fit" (residual above the limit: the identity, the edges disagree with the
    rectangle). T_correction: (4, 4) cell-frame correction, a rotation about the vertical
    through `pivot` and a horizontal shift, applied after the plane alignment.
    points_per_edge: boundary points used per edge (`EDGE_NAMES`); rmse: their distance to
    the model [m]; pinned: (x, y, yaw) whether the points' noise leaves each pinned to
    `max_std`; std: how well the fit knows x [m], y [m] and yaw [rad], the plane's height
    error included (inf when not pinned at all).
    """

    status: str
    T_correction: np.ndarray
    points_per_edge: tuple[int, ...]
    rmse: float
    pinned: tuple[bool, bool, bool]
    std: np.ndarray

    @property
    def shift(self) -> np.ndarray:
        """(2,) horizontal shift the correction gives the cell origin [m]."""
        return self.T_correction[:2, 3].copy()

    @property
    def yaw(self) -> float:
        """Rotation of the correction about the vertical [rad]."""
        return float(np.arctan2(self.T_correction[1, 0], self.T_correction[0, 0]))

    def summary(self) -> dict:
        return {
            "status": self.status,
            "shift_mm": (self.shift * 1000.0).tolist(),
            "yaw_deg": float(np.rad2deg(self.yaw)),
            "rmse_mm": self.rmse * 1000.0,
            "pinned": dict(zip(("x", "y", "yaw"), self.pinned)),
            "points_per_edge": dict(zip(EDGE_NAMES, self.points_per_edge)),
        }


def no_table_fit(status: str, n_edges: int = 4) -> TableEdgeFit:
    """The identity fit with `status` (nothing seen, nothing applied)."""
    return TableEdgeFit(status, np.eye(4), (0,) * n_edges, float("nan"), (False, False, False), np.full(3, np.inf))


class _PixelClasses(NamedTuple):
    """(H, W) masks of one depth image: `table` (valid, on the plane), `front` (valid, above
    it: an occluder) and `behind` (valid, below it: the floor beyond the table)."""

    table: np.ndarray
    front: np.ndarray
    behind: np.ndarray


def _shifted(mask: np.ndarray, dr: int, dc: int, fill: bool) -> np.ndarray:
    """mask[r + dr, c + dc] at every (r, c); `fill` where that falls outside the image."""
    h, w = mask.shape
    out = np.full_like(mask, fill)
    out[max(0, -dr) : h - max(0, dr), max(0, -dc) : w - max(0, dc)] = mask[
        max(0, dr) : h - max(0, -dr), max(0, dc) : w - max(0, -dc)
    ]
    return out


def _boundary_pixels(
    frame: Frame, plane: TablePlane, threshold: float, raw_depth: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Table pixels next to a non-table pixel, and the per-pixel classes.

    Returns flat indices (B,) of the boundary pixels, their camera-frame rays (B, 3) cut
    with the plane, the (H, W) masks `table` (valid, near the plane) and `front` (valid,
    above the plane: an occluder), and the (H, W) height above the plane [m] of the
    sensor's own `raw_depth`.
    """
    h, w = frame.depth.shape
    R, t = frame.T_world_camera[:3, :3], frame.T_world_camera[:3, 3]
    n_camera, d_camera = R.T @ plane.normal, float(plane.normal @ t + plane.offset)
    rays = pixel_rays(frame.intrinsics)  # (H*W, 3), z = 1
    distortion = frame.intrinsics.distortion
    if distortion is None or not np.any(np.asarray(distortion) != 0):  # rays separate into columns and rows: 10x faster
        grid = rays.reshape(h, w, 3)
        along = (n_camera[0] * grid[0, :, 0]).astype(np.float32)[None, :] + (
            n_camera[1] * grid[:, 0, 1] + n_camera[2]
        ).astype(np.float32)[:, None]
    else:
        along = (rays @ n_camera).reshape(h, w).astype(np.float32)  # plane normal . ray
    depth = frame.depth
    height = depth * along + np.float32(d_camera)  # (H, W) height above the plane [m]
    valid = depth > 0
    table = valid & (np.abs(height) < threshold)
    front = valid & (height >= threshold)
    inner = table.copy()
    for dr, dc in _STEPS:
        inner &= _shifted(table, dr, dc, fill=True)  # the image border is no table edge
    pixels = np.flatnonzero(table & ~inner)
    scale = -d_camera / (rays[pixels] @ n_camera)  # ray length to the plane
    return pixels, rays[pixels] * scale[:, None], table, front, raw_depth * along + np.float32(d_camera)


def _sensor_loses_edge_pixels(
    pixels: np.ndarray, raw_depth: np.ndarray, raw_height: np.ndarray, threshold: float, steps: int = 4
) -> bool:
    """Whether the sensor itself loses the pixels at the table's edge (drops them, as the
    Kinect does, or reads them flying between table and floor), rather than showing the
    floor right beyond the table's last pixel (a sensor or renderer without mixed pixels).

    From each boundary pixel (`pixels`, flat) outward in the 4 image directions, in the
    sensor's own (H, W) depth and height above the plane [m]: the first pixel that is not
    the table's, if it is not in front of the table, is on a sensor without mixed pixels
    the floor, steady with the pixel beyond it.
    """
    h, w = raw_depth.shape
    rows, cols = pixels // w, pixels % w
    clean = lost = 0
    for dr, dc in _STEPS:
        found = np.zeros(len(pixels), dtype=bool)
        for k in range(1, steps + 1):
            r, c = rows + k * dr, cols + k * dc
            inside = (
                (r >= 0) & (r < h) & (c >= 0) & (c < w) & (r + dr >= 0) & (r + dr < h) & (c + dc >= 0) & (c + dc < w)
            )
            r, c = np.where(inside, r, 0), np.where(inside, c, 0)
            d, height = raw_depth[r, c], raw_height[r, c]
            first = inside & ~found & ~((d > 0) & (np.abs(height) < threshold))  # left the table here
            found |= first | ~inside
            behind = first & ((d <= 0) | (height < -threshold))  # not an occluder in front of the table
            d2, h2 = raw_depth[r + dr * inside, c + dc * inside], raw_height[r + dr * inside, c + dc * inside]
            steady = behind & (d > 0) & (height < -FLOOR_DEPTH) & (h2 < -FLOOR_DEPTH) & (np.abs(d - d2) < 0.03 * d)
            clean += int(np.sum(steady))
            lost += int(np.sum(behind & ~steady))
    return lost >= clean


def _pixel_offsets(points_believed: np.ndarray, frame: Frame, invalid_radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Expected inset [m] of a boundary pixel from an edge, and the edge's outward image step.

    points_believed: (B, 3) boundary points in the camera's calibrated cell frame. For
    each point and each edge family (normal along x, normal along y) returns the inset
    (B, 2) [m] and the dominant 4-neighbour step toward +normal (B, 2, 2) in (row, col).
    """
    eps = 0.01
    u0, v0, _ = project(points_believed, frame)
    per_metre = []
    for axis in (0, 1):
        moved = points_believed.copy()
        moved[:, axis] += eps
        u, v, _ = project(moved, frame)
        per_metre.append(np.stack([u - u0, v - v0], axis=1) / eps)  # (B, 2) px per metre along the axis
    insets, steps = np.zeros((len(points_believed), 2)), np.zeros((len(points_believed), 2, 2), dtype=np.int64)
    for family in (0, 1):  # family 0: edge normal along x, edge runs along y
        normal_px, along_px = per_metre[family], per_metre[1 - family]
        n = np.stack([-along_px[:, 1], along_px[:, 0]], axis=1)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        n *= np.sign(np.einsum("ij,ij->i", n, normal_px))[:, None]  # image normal toward +axis
        au, av = np.abs(n[:, 0]), np.abs(n[:, 1])
        inset_px = invalid_radius * (au + av) + np.maximum(au, av) / 2.0
        insets[:, family] = inset_px / np.maximum(np.einsum("ij,ij->i", n, normal_px), 1e-9)
        horizontal = au >= av
        steps[:, family, 0] = np.where(horizontal, 0, np.sign(n[:, 1]))
        steps[:, family, 1] = np.where(horizontal, np.sign(n[:, 0]), 0)
    return insets, steps


def _clear_outside(
    pixels: np.ndarray,
    steps: np.ndarray,
    classes: _PixelClasses,
    n_steps: int,
    walk_steps: int,
) -> np.ndarray:
    """(B,) whether beyond each boundary pixel (along its (B, 2) step) the table really ends.

    The `n_steps` pixels beyond must be inside the image, not table (no hole) and not in
    front of the plane (no occluder); and the first valid pixel within `walk_steps` must
    lie below the table (the floor) or there is none: an occluder seen across a band of
    invalid pixels (a sensor that drops the pixels at a depth jump leaves one wider than
    `n_steps`) makes a boundary that is no edge of the table.
    """
    h, w = classes.table.shape
    rows, cols = pixels // w, pixels % w
    ok = np.ones(len(pixels), dtype=bool)
    resolved = np.zeros(len(pixels), dtype=bool)
    for k in range(1, max(n_steps, walk_steps) + 1):
        r, c = rows + k * steps[:, 0], cols + k * steps[:, 1]
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        r, c = np.where(inside, r, 0), np.where(inside, c, 0)
        table_or_front = classes.table[r, c] | classes.front[r, c]
        if k <= n_steps:
            ok &= inside & ~table_or_front
        if k <= walk_steps:
            ok &= ~(inside & ~resolved & table_or_front)  # first valid pixel: above or on the table
            resolved |= ~inside | table_or_front | classes.behind[r, c]
    return ok


def _pinned_directions(
    H: np.ndarray, noise: float, options: TableEdgeOptions
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eigenvalues (3,), eigenvectors (3, 3) of the (theta, tx, ty) normal matrix H with theta
    scaled to motion at `rotation_length`, and which of them the data pins within `max_std`."""
    S = np.array([options.rotation_length, 1.0, 1.0])
    values, vectors = np.linalg.eigh(H / np.outer(S, S))
    return values, vectors, noise / np.sqrt(np.maximum(values, 1e-30)) <= options.max_std


def _fit_status(pinned: np.ndarray) -> str:
    if not np.any(pinned):
        return "not_visible"
    return "fitted" if np.all(pinned) else "partial"


class _EdgeAssignment(NamedTuple):
    """Each boundary point's edge under the current in-plane correction.

    moved: (B, 2) points after the correction, cell frame [m]; edge: (B,) index into
    `EDGE_NAMES`; residual: (B,) signed distance beyond where the model puts the point [m];
    use: (B,) whether the point counts (on its edge's segment, clear outside, within the band).
    """

    moved: np.ndarray
    edge: np.ndarray
    residual: np.ndarray
    use: np.ndarray


def _rotation_2d(theta: float) -> np.ndarray:
    """(2, 2) rotation by `theta` [rad] about the vertical."""
    return np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])


def _boundary_points_in_cell(
    rays_on_plane: np.ndarray, T_world_camera: np.ndarray, T_plane: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Boundary points (B, 3) in the calibrated cell frame, and (B, 2) their x, y after `T_plane` [m]."""
    believed = rays_on_plane @ T_world_camera[:3, :3].T + T_world_camera[:3, 3]
    aligned = believed @ T_plane[:3, :3].T + T_plane[:3, 3]
    return believed, aligned[:, :2]


def _near_edge_lines(q: np.ndarray, half: np.ndarray, band: float) -> np.ndarray:
    """(B,) whether each (B, 2) point lies within `band` [m] of some edge line (`half`: (4,) [m])."""
    return np.min(np.abs(np.abs(q) - half[[0, 2]]), axis=1) < band


def _clear_beyond_each_edge(
    pixels: np.ndarray, steps: np.ndarray, classes: _PixelClasses, options: TableEdgeOptions
) -> np.ndarray:
    """(B, 4) whether the pixels beyond each boundary pixel, stepping outward from each edge
    (`steps`: (B, 2, 2) per edge family, toward +normal), are clear (see `_clear_outside`)."""
    clear = np.zeros((len(pixels), 4), dtype=bool)
    for k in range(4):
        family, sign = _NORMAL_AXIS[k], _OUTWARD[k, _NORMAL_AXIS[k]]
        clear[:, k] = _clear_outside(
            pixels, steps[:, family] * int(sign), classes, options.outward_steps, options.occluder_steps
        )
    return clear


def _assign_edges(
    q: np.ndarray,
    theta: float,
    shift: np.ndarray,
    pivot_xy: np.ndarray,
    half: np.ndarray,
    insets: np.ndarray,
    clear: np.ndarray,
    band: float,
) -> _EdgeAssignment:
    """Move the (B, 2) points by (theta [rad] about `pivot_xy`, `shift` [m]), give each the
    nearest edge it may belong to, and its residual to the model: `insets` (B, 2) [m] inside
    that edge line. Points within `band` [m] of a corner, or with no clear edge, are not used."""
    along_half = half[[2, 2, 0, 0]]  # each edge's half length
    moved = (q - pivot_xy) @ _rotation_2d(theta).T + pivot_xy + shift  # (B, 2)
    distance = moved @ _OUTWARD.T - half  # (B, 4) signed distance beyond each edge line
    along = np.abs(moved @ _OUTWARD[:, ::-1].T)  # (B, 4) |coordinate along each edge|
    on_segment = along < along_half - band  # away from the corners, where edges are ambiguous
    score = np.where(on_segment & clear, np.abs(distance), np.inf)
    edge = np.argmin(score, axis=1)
    rows = np.arange(len(q))
    residual = distance[rows, edge] + insets[rows, _NORMAL_AXIS[edge]]
    use = np.isfinite(score[rows, edge]) & (np.abs(residual) < band)
    return _EdgeAssignment(moved, edge, residual, use)


def _weighted_jacobian(
    assignment: _EdgeAssignment, pivot_xy: np.ndarray, band: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Over the used points: residuals (K,), d residual / d (theta [rad], tx, ty [m]) (K, 3)
    and their Tukey weights (K,) for `band` [m]."""
    use = assignment.use
    r = assignment.residual[use]
    m = _OUTWARD[assignment.edge[use]]  # (K, 2)
    lever = assignment.moved[use] - pivot_xy
    J = np.stack([m[:, 1] * lever[:, 0] - m[:, 0] * lever[:, 1], m[:, 0], m[:, 1]], axis=1)
    return r, J, (1.0 - (r / band) ** 2) ** 2


def _robust_step(
    assignment: _EdgeAssignment, pivot_xy: np.ndarray, band: float, options: TableEdgeOptions
) -> tuple[np.ndarray, np.ndarray]:
    """One Tukey-weighted Gauss-Newton step (3,) in (theta [rad], tx, ty [m]) over the used
    points, taken only along the directions the edges pin, and the normal matrix H (3, 3)."""
    r, J, w = _weighted_jacobian(assignment, pivot_xy, band)
    H = (J * w[:, None]).T @ J
    g = (J * w[:, None]).T @ r
    noise = max(options.point_noise, float(np.sqrt(np.sum(w * r**2) / max(np.sum(w), 1e-12))))
    values, vectors, pinned_directions = _pinned_directions(H, noise, options)
    S = np.array([options.rotation_length, 1.0, 1.0])
    coeff = np.where(pinned_directions, -(vectors.T @ (g / S)) / np.maximum(values, 1e-30), 0.0)
    step = (vectors @ coeff) / S  # only along what the edges pin: the rest keeps the calibration
    return step, H


def _plane_height_sensitivity(believed: np.ndarray, T_world_camera: np.ndarray, T_plane: np.ndarray) -> np.ndarray:
    """(B, 2) how far each boundary point (B, 3) slides on the table [m] per metre the
    fitted plane is too high: along its ray, by the cotangent of the ray's elevation."""
    rays = (believed - T_world_camera[:3, 3]) @ T_plane[:3, :3].T
    return rays[:, :2] / np.minimum(rays[:, 2:3], -1e-6)


def _plane_height_std(
    assignment: _EdgeAssignment,
    sensitivity: np.ndarray,
    pivot_xy: np.ndarray,
    H: np.ndarray,
    options: TableEdgeOptions,
) -> np.ndarray:
    """(3,) std of (theta [rad], tx, ty [m]) from the fitted plane's local height error
    (`plane_height_std`), one error per edge (it is systematic along an edge: averaging the
    edge's points does not reduce it, and the far edge seen at a grazing angle is where it
    matters). `sensitivity`: (B, 2) of `_plane_height_sensitivity`."""
    _, J, w = _weighted_jacobian(assignment, pivot_xy, options.bands[-1])
    use = assignment.use
    edge = assignment.edge[use]
    slide = np.einsum("ij,ij->i", _OUTWARD[edge], sensitivity[use])  # (K,) residual per metre of height
    H_inverse = np.linalg.pinv(H)
    variance = np.zeros(3)
    for k in range(4):
        on_edge = edge == k
        moved = H_inverse @ ((J[on_edge] * w[on_edge, None]).T @ slide[on_edge])
        variance += moved**2
    return options.plane_height_std * np.sqrt(variance)


def _refine_correction(
    q: np.ndarray,
    pivot_xy: np.ndarray,
    half: np.ndarray,
    insets: np.ndarray,
    clear: np.ndarray,
    options: TableEdgeOptions,
) -> tuple[float, np.ndarray, _EdgeAssignment, np.ndarray] | None:
    """Gauss-Newton over the shrinking `options.bands`, from the identity.

    Returns theta [rad], shift (2,) [m], the last iteration's assignment and normal matrix
    H (3, 3); None when an iteration keeps fewer than `min_points` points.
    """
    theta, shift = 0.0, np.zeros(2)
    assignment, H = None, np.zeros((3, 3))
    for band in options.bands:
        assignment = _assign_edges(q, theta, shift, pivot_xy, half, insets, clear, band)
        if assignment.use.sum() < options.min_points:
            return None
        step, H = _robust_step(assignment, pivot_xy, band, options)
        theta += float(step[0])
        shift = shift + step[1:]
    if assignment is None:
        return None
    return theta, shift, assignment, H


def _pinned_axes_and_std(H: np.ndarray, noise: float, options: TableEdgeOptions) -> tuple[np.ndarray, np.ndarray]:
    """(3,) whether the data pins x, y and yaw each on its own, and (3,) their std [m, m, rad] (inf where not)."""
    _, vectors, pinned_directions = _pinned_directions(H, noise, options)
    kept = vectors[:, pinned_directions]
    axis_pinned = np.linalg.norm(kept, axis=1) > 0.99 if kept.size else np.zeros(3, dtype=bool)
    axis_pinned = axis_pinned[[1, 2, 0]]  # (theta, tx, ty) -> (x, y, yaw)
    std = noise * np.sqrt(np.abs(np.diag(np.linalg.pinv(H)))) if np.any(pinned_directions) else np.full(3, np.inf)
    return axis_pinned, np.where(axis_pinned, std[[1, 2, 0]], np.inf)


def _in_plane_correction(theta: float, shift: np.ndarray, pivot_xy: np.ndarray) -> np.ndarray:
    """(4, 4) rotation by `theta` [rad] about the vertical through `pivot_xy`, then `shift` [m]."""
    T_fit = np.eye(4)
    T_fit[:2, :2] = _rotation_2d(theta)
    T_fit[:2, 3] = pivot_xy + shift - T_fit[:2, :2] @ pivot_xy
    return T_fit


def _edge_fit(
    theta: float,
    shift: np.ndarray,
    assignment: _EdgeAssignment,
    H: np.ndarray,
    pivot_xy: np.ndarray,
    sensitivity: np.ndarray,
    options: TableEdgeOptions,
) -> TableEdgeFit:
    """The fit's status, counts, rmse and std from the converged correction and last
    assignment; the std counts the plane's height error (`_plane_height_std`) besides the
    points' noise, the pinning only the noise (what the data pins, not how exactly)."""
    use = assignment.use
    counts = tuple(int(n) for n in np.bincount(assignment.edge[use], minlength=4))
    rmse = float(np.sqrt(np.mean(assignment.residual[use] ** 2)))
    axis_pinned, noise_std = _pinned_axes_and_std(H, max(options.point_noise, rmse), options)
    std = np.hypot(noise_std, _plane_height_std(assignment, sensitivity, pivot_xy, H, options)[[1, 2, 0]])
    if rmse > options.max_rmse:
        return TableEdgeFit("poor_fit", np.eye(4), counts, rmse, (False, False, False), std)
    T_fit = _in_plane_correction(theta, shift, pivot_xy)
    return TableEdgeFit(_fit_status(axis_pinned), T_fit, counts, rmse, tuple(bool(p) for p in axis_pinned), std)


def fit_table_edges(
    frame: Frame,
    plane: TablePlane,
    T_plane: np.ndarray,
    rectangle: TableRectangle,
    pivot: np.ndarray,
    options: TableEdgeOptions = TableEdgeOptions(),
    raw_depth: np.ndarray | None = None,
) -> TableEdgeFit:
    """Fit the known table rectangle to the table boundary `frame` sees.

    raw_depth: the sensor's (H, W) depth when `frame` already had its mixed pixels dropped
    (`perception.mixed_pixels`); None: `frame` is as the sensor gave it, and they are
    dropped here.

    plane: the table plane fitted to this camera's points (cell frame, calibrated pose);
    T_plane: (4, 4) cell-frame correction already found for this camera (its plane
    alignment; identity for the reference camera); pivot: (3,) [m] centre of the yaw and of
    `TableEdgeOptions.rotation_length` (the object centre). Returns the in-plane correction
    to apply after T_plane; motions the visible edges do not pin stay at identity.
    """
    if raw_depth is None:  # a frame as the sensor gave it: drop its mixed pixels as registration does
        raw_depth, frame = frame.depth, drop_mixed_pixels(frame)
    raw = raw_depth
    pixels, rays_on_plane, table, front, raw_height = _boundary_pixels(frame, plane, options.table_threshold, raw)
    if len(pixels) < options.min_points:
        return no_table_fit("not_visible")
    believed, q = _boundary_points_in_cell(rays_on_plane, frame.T_world_camera, T_plane)
    half = rectangle.half_sizes()
    near = _near_edge_lines(q, half, options.bands[0])
    pixels, believed, q = pixels[near], believed[near], q[near]
    sensitivity = _plane_height_sensitivity(believed, frame.T_world_camera, T_plane)
    insets0, steps = _pixel_offsets(believed, frame, 0.0)
    insets1, _ = _pixel_offsets(believed, frame, 1.0)
    classes = _PixelClasses(table, front, (frame.depth > 0) & ~table & ~front)
    clear = _clear_beyond_each_edge(pixels, steps, classes, options)
    pivot_xy = pivot[:2]
    radius = options.invalid_radius
    if radius is None:
        lossy = _sensor_loses_edge_pixels(pixels, raw, raw_height, options.table_threshold)
        radius = options.lossy_radius if lossy else options.clean_radius
    refined = _refine_correction(q, pivot_xy, half, insets0 + radius * (insets1 - insets0), clear, options)
    if refined is None:
        return no_table_fit("not_visible")
    theta, shift, assignment, H = refined
    return _edge_fit(theta, shift, assignment, H, pivot_xy, sensitivity, options)
