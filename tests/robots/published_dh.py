"""Universal Robots' published DH tables, typed in again so tests do not read the
modules' constants, and their forward kinematics written out step by step."""

import numpy as np

# "DH parameters for calculations of kinematics and dynamics" (Universal Robots), [m], [rad].
UR5E = {
    "d": [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996],
    "a": [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0],
    "alpha": [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0],
}
UR5 = {
    "d": [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823],
    "a": [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0],
    "alpha": [np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0],
}


def _rot_z(t: float) -> np.ndarray:
    T = np.eye(4)
    T[:2, :2] = [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]
    return T


def _rot_x(t: float) -> np.ndarray:
    T = np.eye(4)
    T[1:3, 1:3] = [[np.cos(t), -np.sin(t)], [np.sin(t), np.cos(t)]]
    return T


def _trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def dh_fk(q: np.ndarray, table: dict = UR5E) -> np.ndarray:
    """T_base_tool0 (4, 4): Rot_z(q_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i), i = 1..6."""
    T = np.eye(4)
    for i in range(6):
        T = T @ _rot_z(q[i]) @ _trans(0, 0, table["d"][i]) @ _trans(table["a"][i], 0, 0) @ _rot_x(table["alpha"][i])
    return T
