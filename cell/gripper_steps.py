"""The grippers' part of a pick-lift: open to the width the approach was checked with, close
with the planned force, check that both hold, watch them while the arms carry the object,
open at the end. A fault is a `StageAbort` of the stage that asked."""

from __future__ import annotations

from collections.abc import Callable

from cell.hardware.bimanual_cell import SIDES, BimanualCell
from cell.hardware.gripper import GripResult
from cell.pick_lift_options import PickLiftOptions
from cell.stage_abort import StageAbort
from cell.stages import Fault, Stage
from planning.pick_lift_plan import PickLiftPlan
from robots import robotiq_2f140

DEFAULT_FORCE = 60.0  # [N] a close without a force in the plan


def close_forces(plan: PickLiftPlan, options: PickLiftOptions) -> dict[str, float]:
    """Each gripper's closing force [N]: `options.grip_force`, else the plan's, else `DEFAULT_FORCE`."""
    forces = {c.arm: c.force for c in plan.gripper_commands if c.action == "close"}
    return {s: options.grip_force if options.grip_force is not None else forces.get(s, DEFAULT_FORCE) for s in SIDES}


def pre_open(hardware: BimanualCell, plan: PickLiftPlan, options: PickLiftOptions) -> None:
    """Open each gripper to the width the planner checked the approach with (fully without one)."""
    t_close = plan.segment("close").t0
    widths = {c.arm: c.width for c in plan.gripper_commands if c.action == "open" and c.t < t_close}
    opening = {s: widths.get(s, robotiq_2f140.MAX_OPENING) for s in SIDES}
    hardware.grip(opening, None, options.grip_speed)


def close_both(hardware: BimanualCell, plan: PickLiftPlan, options: PickLiftOptions) -> dict[str, GripResult]:
    """Close both grippers at once, each with its force; a gripper fault aborts `close`."""
    force = close_forces(plan, options)
    for side in SIDES:
        hardware.grippers[side].command(robotiq_2f140.MIN_OPENING, force[side], options.grip_speed)
    results = {side: hardware.grippers[side].wait() for side in SIDES}
    faults = {s: r.fault for s, r in results.items() if r.fault}
    if faults:
        raise StageAbort(Stage.CLOSE, Fault.GRIPPER_FAULT, "; ".join(f"{s} gripper: {f}" for s, f in faults.items()))
    return results


def check_held(
    hardware: BimanualCell, stage: Stage, fault: Fault, results: dict[str, GripResult] | None = None
) -> None:
    """Both grippers hold the object (by `results` of a close, else as they report now), or `fault`."""
    held = {s: r.object_detected for s, r in results.items()} if results else hardware.holding()
    empty = [s for s in SIDES if not held[s]]
    if empty:
        what = "closed on nothing" if fault is Fault.GRIPPER_EMPTY else "no longer holds the object"
        raise StageAbort(stage, fault, " and ".join(f"{s} gripper" for s in empty) + f" {what}")


def hold_monitor(hardware: BimanualCell, stage: Stage) -> Callable[[], str | None]:
    """Polled while the arms move with the object: a gripper that lets go stops both."""

    def monitor() -> str | None:
        held = hardware.holding()
        lost = [s for s in SIDES if not held[s]]
        if lost:
            return " and ".join(f"{s} gripper" for s in lost) + f" lost the object during {stage.replace('_', ' ')}"
        return None

    return monitor


RELEASE_POLLS = 3  # consecutive polls the load must stay low: one noisy force sample sets nothing down


class SetDownMonitor:
    """Polled while the arms lower the object: a gripper that lets go stops both, and so does
    the table taking the object before the set-down pose.

    The table taking it early (the object slid down in the grasp, or tilted) shows first
    as force: the arms' tool force sensors (`BimanualCell.vertical_tool_force`, less
    `empty_force`, read with the grippers empty before closing) carry less than
    `release_fraction` of the weight they held when the set-down began, for
    `RELEASE_POLLS` polls in a row. Where the sensors cannot tell (no reading, or a held
    weight under `min_held_weight`), it shows as the arms pushed more than
    `max_following_error` [rad] off where they are driven: the simulated servos yield
    visibly (several degrees), a stiff real UR may stop itself first (a protective stop,
    which stops both arms as any arm fault does). Either way lowering on would push the
    arms against the table; `met_resistance` says the monitor stopped them for it.
    """

    def __init__(
        self,
        hardware: BimanualCell,
        max_following_error: float,
        empty_force: float | None = None,
        release_fraction: float = PickLiftOptions.set_down_release_fraction,
        min_held_weight: float = PickLiftOptions.set_down_min_held_weight,
    ) -> None:
        self.hardware = hardware
        self.max_following_error = max_following_error
        self.empty_force = empty_force
        self.release_fraction = release_fraction
        self.min_held_weight = min_held_weight
        self.met_resistance = False
        self._held = hold_monitor(hardware, Stage.SET_DOWN)
        self._held_weight: float | None = None  # [N] what the arms carried when the set-down began
        self._started = False
        self._light_polls = 0

    def __call__(self) -> str | None:
        lost = self._held()
        if lost is not None:
            return lost
        taken = self._table_took_the_weight()
        if taken is not None:
            self.met_resistance = True
            return taken
        error = self.hardware.following_error()
        if error is not None and error > self.max_following_error:
            self.met_resistance = True
            return f"the arms were pushed {error:.3f} rad off their path during set down"
        return None

    def _carried(self) -> float | None:
        """[N] the weight the arms carry now, or None where the sensors cannot tell."""
        force = self.hardware.vertical_tool_force()
        if force is None or self.empty_force is None:
            return None
        return self.empty_force - force

    def _table_took_the_weight(self) -> str | None:
        carried = self._carried()
        if not self._started:
            self._started = True
            if carried is not None and carried >= self.min_held_weight:
                self._held_weight = carried
            return None
        if self._held_weight is None or carried is None:
            return None
        self._light_polls = self._light_polls + 1 if carried < self.release_fraction * self._held_weight else 0
        if self._light_polls < RELEASE_POLLS:
            return None
        return f"the table has the object: the arms' load fell from {self._held_weight:.1f} N to {carried:.1f} N"


def open_both(hardware: BimanualCell, plan: PickLiftPlan, options: PickLiftOptions) -> None:
    """Open both grippers to the plan's release widths; a gripper fault aborts `open`."""
    widths = {c.arm: c.width for c in plan.gripper_commands if c.action == "open"}
    opening = {s: max(widths.get(s, robotiq_2f140.MAX_OPENING), 0.0) for s in SIDES}
    results = hardware.grip(opening, None, options.grip_speed)
    faults = {s: r.fault for s, r in results.items() if r.fault}
    if faults:
        raise StageAbort(Stage.OPEN, Fault.GRIPPER_FAULT, "; ".join(f"{s} gripper: {f}" for s, f in faults.items()))
