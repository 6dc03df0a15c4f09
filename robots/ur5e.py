"""Universal Robots UR5e: kinematic constants, limits and forward kinematics.

The kinematic constants are Universal Robots' published DH parameters for the UR5e
(standard DH convention). `forward_kinematics` is exactly that DH chain: it returns
the pose of `tool0` (the tool flange) in the arm's `base_link` frame, the same frame
the controller reports TCP poses in when the TCP offset is zero.
"""

from __future__ import annotations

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


def dh_transform(d: float, theta: float, a: float, alpha: float) -> np.ndarray:
    """One standard DH link transform: Rot_z(theta) Trans_z(d) Trans_x(a) Rot_x(alpha)."""
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    return np.array(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0.0, sa, ca, d],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def check_joint_vector(q: np.ndarray) -> np.ndarray:
    """Return q as a float64 (6,) array, raising `JointVectorError` if it is not one."""
    q = np.asarray(q, dtype=np.float64)
    if q.shape != (N_JOINTS,):
        raise JointVectorError(f"a UR5e joint vector has shape (6,), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise JointVectorError(f"joint vector has non-finite values: {q.tolist()}")
    return q


def link_frames(q: np.ndarray) -> np.ndarray:
    """Poses of the six DH frames in `base_link`, (6, 4, 4); the last is `tool0`."""
    q = check_joint_vector(q)
    T = np.eye(4)
    frames = np.empty((N_JOINTS, 4, 4))
    for i in range(N_JOINTS):
        T = T @ dh_transform(DH_D[i], q[i], DH_A[i], DH_ALPHA[i])
        frames[i] = T
    return frames


def forward_kinematics(q: np.ndarray) -> np.ndarray:
    """T_base_tool0: the pose of the tool flange in the arm's `base_link`, (4, 4).

    Args:
        q: joint angles [rad], (6,).
    """
    return link_frames(q)[-1]


def forward_kinematics_batch(q: np.ndarray) -> np.ndarray:
    """T_base_tool0 for many joint vectors at once: (B, 6) -> (B, 4, 4)."""
    q = np.asarray(q, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != N_JOINTS:
        raise JointVectorError(f"a batch of UR5e joint vectors has shape (B, 6), got {q.shape}")
    B = q.shape[0]
    T = np.broadcast_to(np.eye(4), (B, 4, 4)).copy()
    for i in range(N_JOINTS):
        ct, st = np.cos(q[:, i]), np.sin(q[:, i])
        ca, sa = np.cos(DH_ALPHA[i]), np.sin(DH_ALPHA[i])
        A = np.zeros((B, 4, 4))
        A[:, 0, 0], A[:, 0, 1], A[:, 0, 2], A[:, 0, 3] = ct, -st * ca, st * sa, DH_A[i] * ct
        A[:, 1, 0], A[:, 1, 1], A[:, 1, 2], A[:, 1, 3] = st, ct * ca, -ct * sa, DH_A[i] * st
        A[:, 2, 1], A[:, 2, 2], A[:, 2, 3] = sa, ca, DH_D[i]
        A[:, 3, 3] = 1.0
        T = T @ A
    return T
