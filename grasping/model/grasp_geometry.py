"""Differentiable grasp geometry: the 6D rotation representation and control points.

The control points come from `robots.robotiq_2f140.control_points`, which is affine in
the opening width, so cp(w) = cp(0) + w (cp(1) - cp(0)) reproduces it exactly in torch.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from robots import robotiq_2f140 as gripper

_CP_AT_ZERO = torch.as_tensor(gripper.control_points(0.0), dtype=torch.float32)  # (5, 3)
_CP_PER_METRE = torch.as_tensor(gripper.control_points(1.0) - gripper.control_points(0.0), dtype=torch.float32)
SYMMETRIC_PERMUTATION = torch.as_tensor(gripper.SYMMETRIC_PERMUTATION, dtype=torch.long)


def rotation_6d_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    """Continuous 6D rotation (Zhou et al. 2019) to a rotation matrix.

    Gram-Schmidt on the two 3-vectors; they become the matrix's first two columns
    (the grasp's closing x and its y axis), their cross product the approach z.

    Args:
        d6: (..., 6).
    Returns:
        (..., 3, 3) rotations.
    """
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = F.normalize(a1, dim=-1)
    b2 = F.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack([b1, b2, b3], dim=-1)


def matrix_to_rotation_6d(rotation: torch.Tensor) -> torch.Tensor:
    """The 6D representation of rotations (..., 3, 3) -> (..., 6) (first two columns)."""
    return torch.cat([rotation[..., :, 0], rotation[..., :, 1]], dim=-1)


def control_points(rotation: torch.Tensor, translation: torch.Tensor, width: torch.Tensor) -> torch.Tensor:
    """Control points of grasps in the frame of their poses.

    Args:
        rotation: (..., 3, 3) R_frame_grasp.
        translation: (..., 3) grasp origin [m].
        width: (...) opening [m].
    Returns:
        (..., 5, 3) points [m].
    """
    local = _CP_AT_ZERO.to(width) + width[..., None, None] * _CP_PER_METRE.to(width)  # (..., 5, 3)
    return local @ rotation.transpose(-1, -2) + translation[..., None, :]


def pose_control_points(poses: torch.Tensor, widths: torch.Tensor) -> torch.Tensor:
    """Control points from 4x4 poses (..., 4, 4) and widths (...) -> (..., 5, 3)."""
    return control_points(poses[..., :3, :3], poses[..., :3, 3], widths)


def pairwise_control_point_distance(cp_a: torch.Tensor, cp_b: torch.Tensor) -> torch.Tensor:
    """Symmetry-aware control-point distance between every grasp of two sets [m].

    Same definition as `grasping.grasp.control_point_distance`: the mean distance
    between corresponding points, the smaller of the direct and the finger-swapped
    correspondence.

    Args:
        cp_a: (..., P, 5, 3).
        cp_b: (..., Q, 5, 3).
    Returns:
        (..., P, Q) distances.
    """
    a = cp_a.unsqueeze(-3)  # (..., P, 1, 5, 3)
    b = cp_b.unsqueeze(-4)  # (..., 1, Q, 5, 3)
    direct = (a - b).norm(dim=-1).mean(-1)
    swapped = (a - b[..., SYMMETRIC_PERMUTATION.to(cp_b.device), :]).norm(dim=-1).mean(-1)
    return torch.minimum(direct, swapped)


def paired_control_point_distance(cp_a: torch.Tensor, cp_b: torch.Tensor) -> torch.Tensor:
    """Symmetry-aware distance between corresponding grasps: (..., 5, 3) x2 -> (...)."""
    direct = (cp_a - cp_b).norm(dim=-1).mean(-1)
    swapped = (cp_a - cp_b[..., SYMMETRIC_PERMUTATION.to(cp_b.device), :]).norm(dim=-1).mean(-1)
    return torch.minimum(direct, swapped)


def orthonormalize(rotation: np.ndarray) -> np.ndarray:
    """Nearest rotation matrices (..., 3, 3) in float64 (SVD), for strict pose checks."""
    u, _, vt = np.linalg.svd(np.asarray(rotation, dtype=np.float64))
    d = np.sign(np.linalg.det(u @ vt))
    u[..., :, -1] *= d[..., None]
    return u @ vt
