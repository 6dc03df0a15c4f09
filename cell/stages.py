"""The pick-lift routine's stages and faults, as typed values.

Both are `StrEnum`s: code branches on the members (`fault is Fault.GRIPPER_EMPTY`), while
reports, JSON and the command line see their plain names ("gripper_empty").
"""

from __future__ import annotations

from enum import StrEnum


class Stage(StrEnum):
    """The routine's stages, in the order they run."""

    HOME = "home"
    CAPTURE = "capture"
    PERCEIVE = "perceive"
    PREDICT = "predict"
    PLAN = "plan"
    VALIDATE = "validate"
    APPROACH = "approach"
    CLOSE = "close"
    GRASP_CHECK = "grasp_check"
    LIFT = "lift"
    HOLD = "hold"
    HOLD_CHECK = "hold_check"
    SET_DOWN = "set_down"
    OPEN = "open"
    RETREAT = "retreat"
    HOME_RETURN = "home_return"


BEFORE_MOTION: tuple[Stage, ...] = (Stage.CAPTURE, Stage.PERCEIVE, Stage.PREDICT, Stage.PLAN, Stage.VALIDATE)
"""Stages between homing and the pick-lift plan's first motion: the arms are home, the grippers open."""


class Fault(StrEnum):
    """Why a routine stops (`Report.fault`)."""

    NOT_CONFIRMED = "not_confirmed"  # the operator did not give the go-ahead: nothing more was sent
    DEVICE_ERROR = "device_error"  # a device could not be readied for motion, failed or stopped answering
    HOME_BLOCKED = "home_blocked"  # no collision-free move home was found: nothing moved
    CAMERA_EMPTY = "camera_empty"  # a camera returned no depth
    PERCEPTION_FAILED = "perception_failed"  # no object could be registered from the clouds
    CALIBRATION_DRIFT = "calibration_drift"  # the capture says the cameras' calibration is off: run `cell calibrate`
    NO_GRASPS = "no_grasps"  # the grasp source proposed nothing
    NO_FEASIBLE_PLAN = "no_feasible_plan"  # no proposed pair could be planned
    PLAN_INVALID = "plan_invalid"  # the chosen plan failed validation
    ARM_STOPPED = "arm_stopped"  # an arm stopped mid-trajectory (protective stop, fault, Ctrl-C)
    TRAJECTORY_REJECTED = "trajectory_rejected"  # an arm refused a segment (it is not where the segment starts)
    GRIPPER_EMPTY = "gripper_empty"  # a gripper closed on nothing
    OBJECT_SLIPPED = "object_slipped"  # a gripper lost the object (or it did not rise) during lift/hold
    GRIPPER_FAULT = "gripper_fault"  # a gripper reported a fault
