"""Rigid transforms as 4x4 float64 arrays, `T_a_b` the pose of frame b in frame a.

Every function takes a single transform or a stack of them (leading axes broadcast).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike


def pose(rotation: ArrayLike | None = None, translation: ArrayLike | None = None) -> np.ndarray:
    """The pose (..., 4, 4) of a rotation (..., 3, 3) and a translation (..., 3) [m].

    A missing part is the identity / zero; the leading axes of the two broadcast.
    """
    R = np.eye(3) if rotation is None else np.asarray(rotation, dtype=np.float64)
    t = np.zeros(3) if translation is None else np.asarray(translation, dtype=np.float64)
    batch = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    T = np.zeros(batch + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def inverse(T_a_b: ArrayLike) -> np.ndarray:
    """T_b_a (..., 4, 4) of rigid transforms T_a_b (..., 4, 4): [R^T, -R^T t], exact."""
    T = np.asarray(T_a_b, dtype=np.float64)
    R_t = np.swapaxes(T[..., :3, :3], -1, -2)
    return pose(R_t, -(R_t @ T[..., :3, 3, None])[..., 0])


def yaw_rotation(yaw: ArrayLike) -> np.ndarray:
    """Rotation (..., 3, 3) about +z by `yaw` (...,) [rad]."""
    yaw = np.asarray(yaw, dtype=np.float64)
    c, s = np.cos(yaw), np.sin(yaw)
    R = np.zeros(yaw.shape + (3, 3))
    R[..., 0, 0], R[..., 0, 1] = c, -s
    R[..., 1, 0], R[..., 1, 1] = s, c
    R[..., 2, 2] = 1.0
    return R


def rotation_vector(R: ArrayLike) -> np.ndarray:
    """Axis times angle [rad] (..., 3) of rotations (..., 3, 3), angle in [0, pi].

    The angle is atan2(sin, cos), accurate at both ends, where arccos of the trace is
    not; small angles use the series of angle / sin; past 2 pi / 3 the axis comes from
    the symmetric part of R, since the skew part vanishes toward pi.
    """
    R = np.asarray(R, dtype=np.float64)
    vee = np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]], -1)
    sin = np.linalg.norm(vee, axis=-1) / 2.0
    cos = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    angle = np.arctan2(sin, cos)
    small = sin < 1e-6
    scale = np.where(small, 0.5 + angle**2 / 12.0, angle / (2.0 * np.where(small, 1.0, sin)))
    out = vee * scale[..., None]
    wide = cos < -0.5
    if np.any(wide):
        out[wide] = _wide_rotation_vector(R[wide], cos[wide], vee[wide], angle[wide])
    return out


def _wide_rotation_vector(R: np.ndarray, cos: np.ndarray, vee: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotation vectors (M, 3) of rotations (M, 3, 3) by more than 2 pi / 3.

    The symmetric part of R is cos I + (1 - cos) k k^T, so k k^T comes back exactly; its
    largest diagonal entry picks the best-conditioned column, and the skew part (2 sin k)
    gives the axis its sign.
    """
    S = (R + np.swapaxes(R, -1, -2)) / 2.0
    kk = (S - cos[:, None, None] * np.eye(3)) / (1.0 - cos)[:, None, None]  # k k^T
    rows = np.arange(len(R))
    i = np.argmax(np.diagonal(kk, axis1=-2, axis2=-1), axis=-1)
    axis = kk[rows, :, i] / np.sqrt(kk[rows, i, i])[:, None]
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    sign = np.where(np.sum(axis * vee, axis=-1) < 0.0, -1.0, 1.0)
    return axis * (sign * angle)[:, None]
