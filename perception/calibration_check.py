"""Registration as a check of the calibration: small pinned corrections only, drift reported.

A board calibration (`cell calibrate`) is better than anything one capture can measure,
so the capture does not re-estimate the cameras; it checks them. Each camera's view of
the table (its plane: tilt and height; its edges: slide and yaw) says how far that camera
is off the table; ICP on the surfaces both see says how far the second camera is off the
first. A correction of the second camera is applied only in the components (rotation
about and shift at the object centre, per cell axis) that are larger than
`significance` times their uncertainty, which counts the depth camera's systematic error
after calibration (`systematic_translation`, `systematic_rotation`) besides the fit's own.
Any camera or the pair off by more than `max_translation` / `max_rotation_deg` at the
object, beyond the same uncertainty (each component shrunk by it first; for a camera's
table reading also by `significance` times its edge fit's std, which is large where only
the far edge, seen at a grazing angle, reads y), is `calibration_drift`: reported, with
the advice to run `cell calibrate`, and `cell run` stops before moving.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from perception.icp import rotation_from_vector, rotation_to_vector

ADVICE = "the cameras' calibration has drifted: run `cell calibrate` before picking"


@dataclass(frozen=True)
class CalibrationCheckOptions:
    """Thresholds of the check; lengths [m], angles [deg]."""

    max_translation: float = 0.005
    max_rotation_deg: float = 0.5
    significance: float = 2.0
    # a calibrated Kinect's remaining error as a pose error, per cell axis [m]: 1.5 mm from
    # the depth bias left after calibration; along y (the default cameras' viewing
    # direction, seen only at the far table edge 2.1 m away, where +-0.5 px is +-5.6 mm) 3 mm
    systematic_translation: tuple[float, float, float] = (0.0015, 0.003, 0.0015)
    systematic_rotation_deg: float = 0.1


def twist_at(T: np.ndarray, pivot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rotation vector [rad] (3,), shift of `pivot` [m] (3,)) of a (4, 4) cell-frame correction."""
    return rotation_to_vector(T[:3, :3]), T[:3, :3] @ pivot + T[:3, 3] - pivot


def from_twist(rotation: np.ndarray, shift: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    """(4, 4) rotation by `rotation` [rad] about `pivot`, then `shift` [m]."""
    T = np.eye(4)
    T[:3, :3] = rotation_from_vector(rotation)
    T[:3, 3] = pivot + shift - T[:3, :3] @ pivot
    return T


@dataclass(frozen=True)
class CalibrationCheck:
    """What one capture says about the calibration.

    table_offsets: camera name -> (mm, deg) how far the table says that camera is off at
    the object; relative: (mm, deg) how far the surfaces both see say the second camera
    is off the first (the components the table edges set are left to the table check:
    two cameras' table fits differ by both their errors);
    applied: (mm, deg) of the correction applied to the second camera; unchecked: cell
    axes of the second camera's slide/yaw that neither the edges nor ICP pinned;
    drift: any of them beyond the limits; reasons: which.
    """

    drift: bool
    table_offsets: dict[str, tuple[float, float]]
    relative: tuple[float, float]
    applied: tuple[float, float]
    unchecked: tuple[str, ...] = ()
    reasons: tuple[str, ...] = field(default_factory=tuple)

    def summary(self) -> dict:
        return {
            "calibration_drift": self.drift,
            "advice": ADVICE if self.drift else None,
            "reasons": list(self.reasons),
            "table_offsets": {k: {"mm": v[0], "deg": v[1]} for k, v in self.table_offsets.items()},
            "relative": {"mm": self.relative[0], "deg": self.relative[1]},
            "applied": {"mm": self.applied[0], "deg": self.applied[1]},
            "unchecked": list(self.unchecked),
        }


def size_at(T: np.ndarray, pivot: np.ndarray) -> tuple[float, float]:
    """(mm, deg) a correction moves `pivot` and turns."""
    rotation, shift = twist_at(T, pivot)
    return float(np.linalg.norm(shift) * 1000.0), float(np.rad2deg(np.linalg.norm(rotation)))


def shared_surface_part(T: np.ndarray, pivot: np.ndarray, table_pinned: tuple[bool, bool, bool]) -> np.ndarray:
    """T without the components the table edges set (`table_pinned`: x, y, yaw), which the
    per-camera table check covers: what the surfaces both cameras see say about the pair."""
    rotation, shift = twist_at(T, pivot)
    x, y, yaw = table_pinned
    rotation[2] = 0.0 if yaw else rotation[2]
    shift[0], shift[1] = (0.0 if x else shift[0]), (0.0 if y else shift[1])
    return from_twist(rotation, shift, pivot)


def significant_part(
    T: np.ndarray, pivot: np.ndarray, fit_std: float, length: float, options: CalibrationCheckOptions
) -> np.ndarray:
    """The components of correction T (rotation and shift at `pivot`, per cell axis) larger
    than `significance` x their uncertainty: the fit's `fit_std` [m] (rotations at lever
    `length` [m]) with the systematic floor. The rest is the identity (trust the calibration)."""
    rotation, shift = twist_at(T, pivot)
    fit = fit_std if np.isfinite(fit_std) else 0.0
    sigma_t = np.hypot(fit, np.asarray(options.systematic_translation, dtype=np.float64))
    sigma_r = np.hypot(fit / length, np.deg2rad(options.systematic_rotation_deg))
    rotation = np.where(np.abs(rotation) > options.significance * sigma_r, rotation, 0.0)
    shift = np.where(np.abs(shift) > options.significance * sigma_t, shift, 0.0)
    return from_twist(rotation, shift, pivot)


def beyond_uncertainty(
    T: np.ndarray,
    pivot: np.ndarray,
    options: CalibrationCheckOptions,
    fit_shift_std: np.ndarray | None = None,
    fit_rotation_std: np.ndarray | None = None,
) -> tuple[float, float]:
    """(mm, deg) of correction T after each component (rotation and shift at `pivot`, per
    cell axis) is shrunk by its uncertainty: the systematic one with `significance` times
    the fit's own (`fit_shift_std` [m], `fit_rotation_std` [rad], (3,) each; None: exact):
    how far the camera is off for sure."""
    rotation, shift = twist_at(T, pivot)
    fit_t = np.zeros(3) if fit_shift_std is None else np.nan_to_num(fit_shift_std, posinf=0.0)
    fit_r = np.zeros(3) if fit_rotation_std is None else np.nan_to_num(fit_rotation_std, posinf=0.0)
    sigma_t = np.hypot(np.asarray(options.systematic_translation, dtype=np.float64), options.significance * fit_t)
    sigma_r = np.hypot(np.deg2rad(options.systematic_rotation_deg), options.significance * fit_r)
    shift = np.sign(shift) * np.maximum(np.abs(shift) - sigma_t, 0.0)
    rotation = np.sign(rotation) * np.maximum(np.abs(rotation) - sigma_r, 0.0)
    return float(np.linalg.norm(shift) * 1000.0), float(np.rad2deg(np.linalg.norm(rotation)))


def check_calibration(
    camera_names: tuple[str, str],
    T_table: tuple[np.ndarray, np.ndarray],
    table_std: tuple[np.ndarray, np.ndarray],
    T_relative: np.ndarray,
    T_applied: np.ndarray,
    pivot: np.ndarray,
    unchecked: tuple[str, ...],
    options: CalibrationCheckOptions,
) -> CalibrationCheck:
    """Compare each camera's table correction and the pair's relative one with the limits:
    drift where one is beyond them by more than its uncertainty. `table_std`: per camera
    the (3,) std of its table fit's x [m], y [m] and yaw [rad] (`TableEdgeFit.std`; inf
    where the edges do not pin it, and the correction there is the identity)."""
    offsets = {name: size_at(T, pivot) for name, T in zip(camera_names, T_table)}
    relative = size_at(T_relative, pivot)
    reasons = []
    limit_mm, limit_deg = options.max_translation * 1000.0, options.max_rotation_deg
    for name, T, std in zip(camera_names, T_table, table_std):
        std = np.where(np.isfinite(std), std, 0.0)
        mm, deg = beyond_uncertainty(T, pivot, options, np.array([std[0], std[1], 0.0]), np.array([0.0, 0.0, std[2]]))
        if mm > limit_mm or deg > limit_deg:
            seen = offsets[name]
            reasons.append(
                f"the table says camera {name!r} is off by {seen[0]:.1f} mm / {seen[1]:.2f} deg at the object"
            )
    mm, deg = beyond_uncertainty(T_relative, pivot, options)
    if mm > limit_mm or deg > limit_deg:
        reasons.append(
            f"camera {camera_names[1]!r} disagrees with {camera_names[0]!r} by {relative[0]:.1f} mm / {relative[1]:.2f} deg"
        )
    return CalibrationCheck(bool(reasons), offsets, relative, size_at(T_applied, pivot), unchecked, tuple(reasons))
