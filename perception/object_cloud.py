"""The registered object cloud handed to the grasp network."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perception.calibration_check import CalibrationCheck
from perception.table_edges import TableEdgeFit
from perception.table_plane import TablePlane


@dataclass(frozen=True)
class ObjectCloud:
    """The object seen by both cameras, merged in the cell frame.

    points: (N, 3) [m], cell frame, farthest-point sampled; normals: (N, 3) unit,
    pointing out of the object (toward the camera that saw the point).
    T_correction: (4, 4) cell-frame correction applied to the second camera (its refined
    pose is T_correction @ T_world_camera): plane alignment, then the table-edge fit, then ICP. icp_fitness: fraction of the
    second camera's object points that found a partner; icp_rmse: [m].
    plane_residuals: RMS distance of each camera's table inliers to its plane [m];
    table_planes: each camera's table fit (tilt, height tell a calibration's health).
    points_per_camera: object points kept per camera (after outlier removal, before
    sampling). centre, extent: the object's axis-aligned box centre and size [m].
    n_unique: distinct points before padding (fewer than N only for small objects).
    icp_weakest_std: how well the shared surfaces pin the least observed motion [m];
    ICP corrects only motions pinned better than `IcpPrior.degenerate_std`, the rest keep
    the calibration. registration_mode: "icp", or "table_only" when the cameras share too
    little surface for ICP but agree on the object's footprint (only the table planes were
    aligned). free_space_violations: fraction of one camera's object points lying where
    the other camera sees through them (0 for consistent extrinsics; grows with offsets ICP
    cannot observe). table_edges: each camera's fit of the known table rectangle
    (`perception.table_edges.TableEdgeFit`): for the second camera the in-plane part of
    T_correction (slide, yaw); for the reference camera how far its own calibration is
    off the table in-plane (not applied: it is the reference). Its status says what the
    edges pinned: "fitted", "partial", "not_visible", "poor_fit", or "no_table_given".
    calibration_check: what the capture says about the calibration
    (`perception.calibration_check`): T_correction holds only the components of the
    estimated correction larger than their uncertainty; `calibration_drift` is set when a
    camera or the pair is off by more than the limits.
    timings: [s] per stage.
    """

    points: np.ndarray
    normals: np.ndarray
    T_correction: np.ndarray
    icp_fitness: float
    icp_rmse: float
    plane_residuals: tuple[float, ...]
    table_planes: tuple[TablePlane, ...]
    points_per_camera: tuple[int, ...]
    camera_names: tuple[str, ...]
    centre: np.ndarray
    extent: np.ndarray
    n_unique: int
    icp_weakest_std: float = float("nan")
    registration_mode: str = "icp"
    free_space_violations: float = 0.0
    table_edges: tuple[TableEdgeFit, ...] = ()
    calibration_check: CalibrationCheck | None = None
    timings: dict[str, float] = field(default_factory=dict, compare=False)

    def __len__(self) -> int:
        return len(self.points)

    @property
    def calibration_drift(self) -> bool:
        """Whether this capture found the calibration off beyond the limits (run `cell calibrate`)."""
        return self.calibration_check is not None and self.calibration_check.drift

    @property
    def plane_residual(self) -> float:
        """The worst camera's table-plane residual [m]."""
        return max(self.plane_residuals)

    @property
    def correction_translation(self) -> float:
        """How far the correction moves the object's centre [m]."""
        c = self.centre
        return float(np.linalg.norm(self.T_correction[:3, :3] @ c + self.T_correction[:3, 3] - c))

    @property
    def correction_angle(self) -> float:
        """Rotation angle of the correction [rad]."""
        cos = (np.trace(self.T_correction[:3, :3]) - 1.0) / 2.0
        return float(np.arccos(np.clip(cos, -1.0, 1.0)))

    def summary(self) -> dict:
        """Plain-JSON description (no arrays of points)."""
        return {
            "n_points": len(self.points),
            "n_unique": self.n_unique,
            "points_per_camera": dict(zip(self.camera_names, self.points_per_camera)),
            "centre_m": self.centre.tolist(),
            "extent_m": self.extent.tolist(),
            "correction": {
                "translation_mm": self.correction_translation * 1000.0,
                "rotation_deg": float(np.rad2deg(self.correction_angle)),
                "T_correction": self.T_correction.tolist(),
            },
            "icp": {
                "mode": self.registration_mode,
                "fitness": self.icp_fitness,
                "rmse_mm": self.icp_rmse * 1000.0,
                "weakest_std_mm": self.icp_weakest_std * 1000.0,
                "free_space_violations": self.free_space_violations,
            },
            "table_planes": {
                name: {
                    "residual_mm": plane.residual * 1000.0,
                    "tilt_deg": float(np.rad2deg(plane.tilt)),
                    "height_mm": plane.height * 1000.0,
                    "inliers": plane.n_inliers,
                }
                for name, plane in zip(self.camera_names, self.table_planes)
            },
            "table_edges": {name: fit.summary() for name, fit in zip(self.camera_names, self.table_edges)},
            "calibration_drift": self.calibration_drift,
            "calibration_check": None if self.calibration_check is None else self.calibration_check.summary(),
            "timings_ms": {k: v * 1000.0 for k, v in self.timings.items()},
        }
