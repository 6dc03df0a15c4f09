"""Universal Robots UR5e: kinematic constants and limits.

The kinematic constants are Universal Robots' published DH parameters for the UR5e
(standard DH convention). They are the one source of the arm's kinematics: the URDF
(`robots.urdf`) turns them into joint origins, Pinocchio's model of that URDF
(`robots.arm_kinematics`) computes every pose and Jacobian, and the closed-form IK
(`planning.ik`) is derived from them. `tool0` (the tool flange) in the arm's
`base_link` is the frame the controller reports TCP poses in when the TCP offset is zero.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from robots.errors import JointVectorError

LINK_NAMES: tuple[str, ...] = (
    "shoulder_link",
    "upper_arm_link",
    "forearm_link",
    "wrist_1_link",
    "wrist_2_link",
    "wrist_3_link",
)
"""The link each joint moves (URDF/MJCF names; link i rotates about joint i)."""

JOINT_NAMES: tuple[str, ...] = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
N_JOINTS = 6

# Standard DH parameters [m], [rad] (Universal Robots, "DH parameters for calculations
# of kinematics and dynamics", UR5e row).
DH_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
DH_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
DH_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])


class DHParameters(NamedTuple):
    """A standard DH table of a six-joint arm: d [m], a [m], alpha [rad], (6,) each.

    Step i (0-based) is Rot_z(q_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i).
    """

    d: np.ndarray
    a: np.ndarray
    alpha: np.ndarray

    def transform(self, i: int, theta: np.ndarray | float) -> np.ndarray:
        """DH step i at joint angles theta (...,) [rad] -> (..., 4, 4)."""
        theta = np.asarray(theta, dtype=np.float64)
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = np.cos(self.alpha[i]), np.sin(self.alpha[i])
        T = np.zeros(theta.shape + (4, 4))
        T[..., 0, 0], T[..., 0, 1], T[..., 0, 2], T[..., 0, 3] = ct, -st * ca, st * sa, self.a[i] * ct
        T[..., 1, 0], T[..., 1, 1], T[..., 1, 2], T[..., 1, 3] = st, ct * ca, -ct * sa, self.a[i] * st
        T[..., 2, 1], T[..., 2, 2], T[..., 2, 3] = sa, ca, self.d[i]
        T[..., 3, 3] = 1.0
        return T

    def offset(self, i: int) -> np.ndarray:
        """F_i (4, 4): the fixed part of step i, Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i)."""
        return self.transform(i, 0.0)


DH = DHParameters(d=DH_D, a=DH_A, alpha=DH_ALPHA)
"""The UR5e's DH table."""

# Joint position limits [rad]: +-2pi on every joint; the elbow is limited to +-pi
# (its cable routing and self-collision make the rest unusable).
Q_MIN = np.array([-2 * np.pi, -2 * np.pi, -np.pi, -2 * np.pi, -2 * np.pi, -2 * np.pi])
Q_MAX = -Q_MIN

# Velocity limit [rad/s]: 180 deg/s on every joint (UR5e datasheet).
QD_MAX = np.full(N_JOINTS, np.pi)
# Acceleration [rad/s^2] and jerk [rad/s^3] limits: our choice. UR's own default for
# joint moves is 1.4 rad/s^2; we allow 4 rad/s^2 (well below the controller's ~40
# rad/s^2 ceiling, so a large object in hand does not trip a protective stop) and a
# jerk of 20 rad/s^3, which gives ~0.2 s acceleration ramps: smooth for an object
# held by two arms.
QDD_MAX = np.full(N_JOINTS, 4.0)
QDDD_MAX = np.full(N_JOINTS, 20.0)

# Link masses [kg] (UR5e published dynamics parameters, base to wrist 3).
LINK_MASSES = np.array([3.761, 8.058, 2.846, 1.37, 1.3, 0.365])
# Centres of mass [m] in each DH link frame (published UR5e values).
LINK_COMS = np.array(
    [
        [0.0, -0.02561, 0.00193],
        [0.2125, 0.0, 0.11336],
        [0.15, 0.0, 0.0265],
        [0.0, -0.0018, 0.01634],
        [0.0, 0.0018, 0.01634],
        [0.0, 0.0, -0.001159],
    ]
)
# Joint torque limits [N m]: size-3 joints (base, shoulder, elbow) 150, size-1 wrists 28
# (UR5e datasheet / URDF effort limits).
TAU_MAX = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
PAYLOAD_MAX = 5.0  # [kg]
REACH = 0.85  # [m], datasheet reach from the shoulder axis


def check_joint_vector(q: np.ndarray) -> np.ndarray:
    """Return q as a float64 (6,) array, raising `JointVectorError` if it is not one."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (N_JOINTS,):
        raise JointVectorError(f"a UR5e joint vector has shape (6,), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise JointVectorError(f"joint vector has non-finite values: {q.tolist()}")
    return q
