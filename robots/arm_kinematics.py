"""Kinematics of one serial arm from its Pinocchio model, in the arm's base frame.

Pinocchio is the one kinematic model: the URDF built from the arm's DH table
(`robots.urdf`) becomes a `pinocchio.Model`, and every link pose, tool pose, Jacobian and
iterative IK step comes from it. Single configurations go through Pinocchio's own
algorithms. Batches (the collision broad phase over hundreds of configurations, the
residuals of eight IK branches per pose) go through `chain_poses_batch`, which multiplies
out the same model's joint placements and axes in numpy: Pinocchio has no batched
forward kinematics in Python, and copying its poses out one configuration at a time costs
~7 us per arm, ten times the batched product. Tests hold the two equal to 1e-12.

Chain poses are (n + 1, 4, 4): the frames of the n moving links (Pinocchio's `oMi`, the
URDF link frames), then the tool frame.
"""

from __future__ import annotations

import threading
from functools import cache
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from robots import ur5e
from robots.errors import JointVectorError, RobotsError
from robots.urdf import arm_urdf

TOOL_FRAME = "tool0"
_AXIS_OF_JOINT = {"JointModelRX": 0, "JointModelRY": 1, "JointModelRZ": 2}


class CLIKResult(NamedTuple):
    """Where closed-loop IK ended: q (n,) [rad], the remaining pose error (norm of the
    tool's twist to the target, [m] + [rad]) and the iterations it took."""

    q: np.ndarray
    error: float
    iterations: int


class ArmKinematics:
    """Forward kinematics, Jacobians and closed-loop IK of one serial arm.

    Args:
        model: a Pinocchio model of a serial chain of revolute joints about one of their
            frame's axes (RX, RY, RZ: what a URDF `revolute` joint with axis x, y or z
            becomes), joint i the child of joint i - 1.
        tool_frame: the frame whose pose `tool_pose` gives, attached to the last joint.

    Raises:
        RobotsError: the model is not such a chain, or has no frame `tool_frame`.
    """

    def __init__(self, model: pin.Model, tool_frame: str = TOOL_FRAME) -> None:
        n = model.njoints - 1
        if n < 1:
            raise RobotsError("the model has no joints")
        kinds = [joint.shortname() for joint in model.joints[1:]]
        unsupported = sorted({k for k in kinds if k not in _AXIS_OF_JOINT})
        if unsupported:
            raise RobotsError(f"joint types {unsupported} are not supported; allowed: {sorted(_AXIS_OF_JOINT)}")
        if list(model.parents[1:]) != list(range(n)):
            raise RobotsError(f"the model is not a serial chain (joint parents {list(model.parents[1:])})")
        if not model.existFrame(tool_frame):
            names = [frame.name for frame in model.frames]
            raise RobotsError(f"frame {tool_frame!r} does not exist. Available frames: {names}")
        self.model = model
        self.tool_frame = tool_frame
        self.tool_frame_id = model.getFrameId(tool_frame)
        tool = model.frames[self.tool_frame_id]
        if tool.parentJoint != n:
            raise RobotsError(f"frame {tool_frame!r} moves with joint {tool.parentJoint}, not the last joint {n}")
        self._placements = np.stack([model.jointPlacements[j].homogeneous for j in range(1, n + 1)])  # (n, 4, 4)
        axes = np.array([_AXIS_OF_JOINT[k] for k in kinds])
        # Joints grouped by axis; None marks a group of every joint (no masking needed).
        self._axis_groups = [(int(axis), None if np.all(axes == axis) else axes == axis) for axis in np.unique(axes)]
        self._T_last_tool = tool.placement.homogeneous  # (4, 4)
        self._local = threading.local()

    @classmethod
    def from_urdf(cls, urdf: str, tool_frame: str = TOOL_FRAME) -> ArmKinematics:
        """The kinematics of a URDF text's arm."""
        return cls(pin.buildModelFromXML(urdf), tool_frame)

    @property
    def n_joints(self) -> int:
        return self.model.nq

    @property
    def _data(self) -> pin.Data:
        """Pinocchio's work space, one per thread (the model itself is read only)."""
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = self.model.createData()
        return data

    def _check(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (self.n_joints,) or not np.all(np.isfinite(q)):
            raise JointVectorError(f"a joint vector is a finite ({self.n_joints},) array, got shape {q.shape}")
        return q

    # -------------------------------------------------------- one configuration
    def tool_pose(self, q: np.ndarray) -> np.ndarray:
        """T_base_tool (4, 4) at joints q (n,) [rad]."""
        data = self._data
        pin.forwardKinematics(self.model, data, self._check(q))
        return pin.updateFramePlacement(self.model, data, self.tool_frame_id).homogeneous

    def chain_poses(self, q: np.ndarray) -> np.ndarray:
        """Poses (n + 1, 4, 4) in the base of the n links, then the tool, at q (n,) [rad]."""
        data = self._data
        pin.forwardKinematics(self.model, data, self._check(q))
        n = self.n_joints
        out = np.empty((n + 1, 4, 4))
        for j in range(n):
            out[j] = data.oMi[j + 1].homogeneous
        out[n] = pin.updateFramePlacement(self.model, data, self.tool_frame_id).homogeneous
        return out

    def jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tool's geometric Jacobian and pose at q (n,) [rad].

        Returns:
            J: (6, n), the twist [v; w] of the tool frame's origin, in base axes, per joint
                rate (Pinocchio's LOCAL_WORLD_ALIGNED).
            T: (4, 4) T_base_tool.
        """
        model, data = self.model, self._data
        pin.computeJointJacobians(model, data, self._check(q))
        T = pin.updateFramePlacement(model, data, self.tool_frame_id).homogeneous
        J = pin.getFrameJacobian(model, data, self.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)
        return J, T

    def clik(
        self,
        T_base_tool: np.ndarray,
        q_seed: np.ndarray,
        iterations: int = 50,
        tolerance: float = 1e-12,
        damping: float = 1e-6,
    ) -> CLIKResult:
        """Closed-loop IK: damped Gauss-Newton steps on the tool's pose from q_seed (n,).

        The general solver, for an arm or mount without a closed form, and the polish of
        closed-form seeds. Each step is dq = J^T (J J^T + damping^2 I)^-1 e with e the
        tool's twist to the target (Pinocchio's log6, tool frame) and J the tool-frame
        Jacobian; it stops when |e| < `tolerance` or after `iterations` steps. Joint
        limits are not enforced: the caller checks the result.

        Args:
            T_base_tool: (4, 4) target tool pose in the base.
            q_seed: (n,) [rad] start.
            damping: keeps steps finite at singularities (a fraction of the rate [rad]).
        """
        model, data, fid = self.model, self._data, self.tool_frame_id
        target = pin.SE3(np.asarray(T_base_tool, dtype=np.float64))
        q = self._check(q_seed).copy()
        eye = damping**2 * np.eye(6)
        for k in range(iterations + 1):
            pin.computeJointJacobians(model, data, q)
            e = pin.log6(pin.updateFramePlacement(model, data, fid).actInv(target)).vector
            error = float(np.linalg.norm(e))
            if error < tolerance or k == iterations:
                break
            J = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            q += J.T @ np.linalg.solve(J @ J.T + eye, e)
        return CLIKResult(q, error, k)

    # ------------------------------------------------------ many configurations
    def chain_poses_batch(self, q: np.ndarray) -> np.ndarray:
        """`chain_poses` of many configurations: (..., n) [rad] -> (..., n + 1, 4, 4).

        T_link_j = T_link_{j-1} @ placement_j @ Rot(axis_j, q_j). Rot(axis, q) turns the
        two coordinates after the axis, (a, b) = (axis + 1, axis + 2) mod 3, so the local
        transform is the placement with columns a and b turned: one array expression
        for all joints about the same axis, then products down the chain.
        """
        q = np.asarray(q, dtype=np.float64)
        n = self.n_joints
        if q.ndim < 1 or q.shape[-1] != n:
            raise JointVectorError(f"a batch of joint vectors has shape (..., {n}), got {q.shape}")
        c, s = np.cos(q)[..., None], np.sin(q)[..., None]  # (..., n, 1)
        P = self._placements
        local = np.empty(q.shape + (4, 4))
        local[...] = P
        for axis, on_axis in self._axis_groups:
            a, b = (axis + 1) % 3, (axis + 2) % 3
            column_a = c * P[:, :, a] + s * P[:, :, b]  # (..., n, 4)
            column_b = c * P[:, :, b] - s * P[:, :, a]
            if on_axis is not None:  # the joints about other axes keep their columns
                column_a = np.where(on_axis[:, None], column_a, local[..., :, a])
                column_b = np.where(on_axis[:, None], column_b, local[..., :, b])
            local[..., :, a], local[..., :, b] = column_a, column_b
        out = np.empty(q.shape[:-1] + (n + 1, 4, 4))
        out[..., 0, :, :] = local[..., 0, :, :]
        for j in range(1, n):
            np.matmul(out[..., j - 1, :, :], local[..., j, :, :], out=out[..., j, :, :])
        np.matmul(out[..., n - 1, :, :], self._T_last_tool, out=out[..., n, :, :])
        return out

    def tool_poses_batch(self, q: np.ndarray) -> np.ndarray:
        """T_base_tool of many configurations: (..., n) [rad] -> (..., 4, 4)."""
        return self.chain_poses_batch(q)[..., -1, :, :]


@cache
def ur5e_kinematics() -> ArmKinematics:
    """The UR5e's kinematics (tool frame `tool0`), from the URDF of `robots.urdf` (built once)."""
    kinematics = ArmKinematics.from_urdf(arm_urdf(), TOOL_FRAME)
    if kinematics.n_joints != ur5e.N_JOINTS:
        raise RobotsError(f"the UR5e URDF gave {kinematics.n_joints} joints, expected {ur5e.N_JOINTS}")
    return kinematics
