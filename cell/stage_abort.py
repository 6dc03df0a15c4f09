"""A stage of the pick-lift routine that failed: what its pieces raise, and the routine catches."""

from __future__ import annotations

from cell.stages import Fault, Stage


class StageAbort(Exception):
    """A stage failed: its stage, fault class and reason, and for a motion cut short the plan
    time t_plan [s] where it stopped."""

    def __init__(self, stage: Stage | str, fault: Fault | str, reason: str, t_plan: float | None = None) -> None:
        super().__init__(reason)
        # A name that is no member raises here, at once: stages and faults stay typed.
        self.stage, self.fault, self.reason, self.t_plan = Stage(stage), Fault(fault), reason, t_plan
