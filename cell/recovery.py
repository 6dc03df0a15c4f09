"""A safe state after a failed stage: what the routine does, fault by fault (`cell.pick_lift`'s
docstring lists them), and the words the report uses for where the cell was left."""

from __future__ import annotations

from collections.abc import Callable

from cell.gripper_steps import pre_open
from cell.hardware.bimanual_cell import BimanualCell
from cell.pick_lift_options import PickLiftOptions
from cell.stage_abort import StageAbort
from cell.stages import BEFORE_MOTION, Fault, Stage
from planning.pick_lift_plan import PickLiftPlan


def recover(
    hardware: BimanualCell,
    abort: StageAbort,
    plan: PickLiftPlan | None,
    options: PickLiftOptions,
    commanded: bool,
    event: Callable[[str], None],
) -> str:
    """Bring the cell to a safe state after `abort`; returns a description of it.

    commanded: whether anything was sent to the arms or grippers in this run.
    event: notes what was found on the way (the arms' faults).
    """
    hw = hardware
    hw.stop()
    if not commanded:
        return "nothing moved"
    if abort.fault in (Fault.ARM_STOPPED, Fault.DEVICE_ERROR):
        try:
            faults = hw.faults()
        except Exception as error:  # the arm that failed may not answer any more
            faults = {"state": f"unreadable ({error})"}
        event(f"arms stopped; faults: {faults or 'none'}")
        state = "arms stopped (" + (", ".join(f"{s}: {f}" for s, f in faults.items()) or "no fault") + ")"
        return state + ("; grippers as they are" if abort.fault is Fault.DEVICE_ERROR else "")
    if abort.fault is Fault.GRIPPER_EMPTY and plan is not None:
        return _release_and_retreat(hw, plan, options)
    if abort.fault in (Fault.OBJECT_SLIPPED, Fault.GRIPPER_FAULT):
        try:
            hw.open_grippers()
        except Exception as error:
            return f"arms stopped; opening the grippers failed: {error}"
        return "arms stopped, grippers open"
    if abort.stage in BEFORE_MOTION or (abort.stage is Stage.APPROACH and abort.fault is Fault.NOT_CONFIRMED):
        return "arms at home, grippers open"
    return "arms stopped"


def _release_and_retreat(hw: BimanualCell, plan: PickLiftPlan, options: PickLiftOptions) -> str:
    """After closing on nothing: open to the approach's checked width, back out along the approach, home."""
    try:
        pre_open(hw, plan, options)  # back to the opening the approach was checked with
    except Exception as error:
        return f"arms stopped; opening the grippers failed: {error}"
    try:
        for names in (("approach",), ("approach_transit",)):
            seg = plan.segment(names[0])
            inside = (plan.t >= seg.t0 - 1e-9) & (plan.t <= seg.t1 + 1e-9)
            t, q = plan.t[inside], plan.q[inside][::-1]
            result = hw.execute(t - t[0], q)
            if not result.completed:
                return f"released; retreat stopped: {result.describe()}"
    except Exception as error:  # a failing retreat must still report
        return f"released; retreat failed: {error}"
    return "released and home"
