"""Back-projection (with distortion), projection, the table plane fit and grid outliers."""

from __future__ import annotations

import numpy as np
import pytest

from perception.backproject import pixel_rays, project, valid_pixels, workspace_points
from perception.errors import CaptureError, TablePlaneError
from perception.frame import CameraIntrinsics, Frame
from perception.organized import PixelGrid, grid_inliers
from perception.table_plane import fit_table_plane

DISTORTION = np.array([0.25, -0.1, 0.002, -0.001, 0.02])  # k1 k2 p1 p2 k3, strong barrel


def _frame(depth: np.ndarray, distortion=None, T=None) -> Frame:
    h, w = depth.shape
    K = CameraIntrinsics(w, h, 120.0, 118.0, w / 2 - 0.5, h / 2 + 0.5, distortion)
    return Frame(depth.astype(np.float32), K, np.eye(4) if T is None else T, "cam")


def test_undistorted_rays_invert_the_projection() -> None:
    frame = _frame(np.ones((60, 80)), DISTORTION)
    rays = pixel_rays(frame.intrinsics)  # (H*W, 3), z = 1
    u, v, z = project(rays * 1.7, frame)  # the 3-D points those pixels see at 1.7 m
    rows, cols = np.divmod(np.arange(60 * 80), 80)
    assert np.allclose(z, 1.7)
    assert np.abs(u - cols).max() < 1e-3 and np.abs(v - rows).max() < 1e-3
    plain = pixel_rays(_frame(np.ones((60, 80))).intrinsics)
    assert np.abs(rays - plain)[:, :2].max() > 0.01  # the distortion changed the corner rays


def test_workspace_crop_and_stride() -> None:
    depth = np.full((40, 60), 2.0)
    depth[:, :30] = 0.0  # left half invalid
    T = np.eye(4)
    T[2, 3] = 2.5  # camera 2.5 m up, looking along +z: points at z = 4.5 m
    frame = _frame(depth, T=T)
    pixels = valid_pixels(frame, stride=2)
    assert np.all(pixels % 60 >= 30) and np.all((pixels // 60) % 2 == 0) and np.all((pixels % 60) % 2 == 0)
    points, kept = workspace_points(frame, np.array([0.0, -1.0, 4.0]), np.array([1.0, 1.0, 5.0]), stride=2)
    assert len(points) == len(kept) > 0 and np.all(points[:, 0] >= 0) and np.allclose(points[:, 2], 4.5)
    with pytest.raises(CaptureError, match="all zero"):
        valid_pixels(_frame(np.zeros((4, 4))))


def test_table_plane_fit_reports_tilt_and_refuses_a_wall() -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.5, 0.5, size=(4000, 2))
    tilt = np.deg2rad(2.0)
    table = np.column_stack([xy, 0.01 + np.tan(tilt) * xy[:, 0] + rng.normal(0, 0.001, len(xy))])
    clutter = rng.uniform([-0.2, -0.2, 0.05], [0.2, 0.2, 0.4], size=(800, 3))
    plane = fit_table_plane(np.vstack([table, clutter]), rng)
    assert np.rad2deg(plane.tilt) == pytest.approx(2.0, abs=0.1)
    assert plane.height == pytest.approx(0.01, abs=0.002) and plane.residual < 0.0015
    wall = np.column_stack([rng.normal(0, 0.001, 3000), rng.uniform(-0.5, 0.5, (3000, 2))])
    with pytest.raises(TablePlaneError, match="no table plane within 10 deg"):
        fit_table_plane(wall, rng, camera_name="cam")


def test_grid_outliers_drop_flying_pixels() -> None:
    rows, cols = np.mgrid[0:20, 0:20]
    points = np.column_stack([cols.ravel() * 0.005, rows.ravel() * 0.005, np.full(400, 1.0)])
    pixels = rows.ravel() * 2 * 40 + cols.ravel() * 2  # stride-2 grid of a 40 x 40 image
    points[210] += (0.0, 0.0, 0.3)  # a flying pixel 30 cm off the surface
    keep = grid_inliers(PixelGrid(points, pixels, (40, 40), 2), std_ratio=3.0, radius=0.02)
    assert not keep[210] and keep.sum() >= 390
