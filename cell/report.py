"""What one pick-lift attempt did: the `Report` the routine returns."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cell.stages import Fault, Stage
from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp, Grasp
from perception.frame import Frame
from perception.object_cloud import ObjectCloud
from planning.pick_lift_plan import PickLiftPlan
from planning.rejection import Rejection, count_by_code

STAGES: tuple[Stage, ...] = tuple(Stage)
"""The routine's stages in order; `Report.failure_stage` is one of them."""

FAULTS: tuple[Fault, ...] = tuple(Fault)
"""Why a routine stops; `Report.fault` is one of them (None on success)."""


@dataclass(frozen=True)
class StageRecord:
    """One stage as it ran: wall time [s] (computing and waiting), and the robot's clock time
    [s] it took (the simulation's clock in a dry run; equal to the wall time on the real cell)."""

    name: Stage
    ok: bool
    wall_time: float
    detail: str = ""
    robot_time: float | None = None


@dataclass(frozen=True)
class AttemptRecord:
    """An earlier attempt of the same run that failed (`Report.earlier_attempts`)."""

    attempt: int
    failure_stage: Stage | None
    fault: Fault | None
    failure_reason: str | None
    safe_state: str

    def describe(self) -> str:
        return f"attempt {self.attempt} failed at {self.failure_stage} ({self.fault}): {self.failure_reason}; {self.safe_state}"


@dataclass(frozen=True)
class Artifacts:
    """What the routine computed on the way (for the preview); never serialised."""

    frames: list[Frame] = field(default_factory=list)
    cloud: ObjectCloud | None = None
    candidates: GraspCandidates = field(default_factory=GraspCandidates.empty)
    plan: PickLiftPlan | None = None


@dataclass(frozen=True)
class Report:
    """The outcome of one pick-lift attempt.

    success: the object was lifted, held with both grippers, set down and released.
    outcome: "lifted" (success), "planned" (planning only: nothing was told to move),
        or "failed".
    failure_stage / fault / failure_reason: where, what class (`FAULTS`) and why it
        stopped; None on success.
    safe_state: what the routine left the cell in ("home", "released and home",
        "arms stopped", ...).
    pair / pair_index / assignment: the executed pair, its rank among the proposals and
        which arm took which grasp.
    object_lift [m]: how far the object rose, measured (simulation only; None on the
        real cell). planned_lift [m]: how far the plan lifts the grippers.
    grip_widths [m]: each gripper's opening after closing.
    attempts: how many grasps were tried (`PickLiftOptions.attempts`).
    earlier_attempts: the attempts before the last one, each with its fault and the
        state it left the cell in (the report's own fields describe the last attempt).
    stages: every stage run, in order (over all attempts), with its times.
    rejections: why the planner turned down the pairs ranked before the chosen one (or
        every pair, when none could be planned), last attempt.
    """

    success: bool
    outcome: str
    failure_stage: Stage | None = None
    fault: Fault | None = None
    failure_reason: str | None = None
    safe_state: str = ""
    pair: BimanualGrasp | None = None
    pair_index: int | None = None
    assignment: dict[str, str] | None = None
    object_lift: float | None = None
    planned_lift: float | None = None
    grip_widths: dict[str, float] = field(default_factory=dict)
    n_points: int = 0
    n_pairs: int = 0
    attempts: int = 1
    earlier_attempts: tuple[AttemptRecord, ...] = ()
    stages: tuple[StageRecord, ...] = ()
    events: tuple[str, ...] = ()
    rejections: tuple[Rejection, ...] = ()
    artifacts: Artifacts = field(default_factory=Artifacts, repr=False, compare=False)

    @property
    def stage_timings(self) -> dict[str, float]:
        """Wall time per stage [s] (summed over attempts)."""
        out: dict[str, float] = {}
        for s in self.stages:
            out[s.name] = out.get(s.name, 0.0) + s.wall_time
        return out

    @property
    def robot_timings(self) -> dict[str, float]:
        """Robot-clock time per stage [s] (simulated time in a dry run; summed over attempts)."""
        out: dict[str, float] = {}
        for s in self.stages:
            if s.robot_time is not None:
                out[s.name] = out.get(s.name, 0.0) + s.robot_time
        return out

    def summary(self) -> str:
        """One paragraph: the outcome, then what the earlier attempts did."""
        of = f" on attempt {self.attempts} of {self.attempts}" if self.attempts > 1 else ""
        if self.success:
            lift = f", object rose {100 * self.object_lift:.1f} cm" if self.object_lift is not None else ""
            text = f"success{of}: lifted with pair #{self.pair_index}{lift}; cell left {self.safe_state}"
        elif self.outcome == "planned":
            text = f"planned pair #{self.pair_index} (not executed: pass --execute to move the robot)"
        else:
            text = (
                f"failed at {self.failure_stage} ({self.fault}){of}: {self.failure_reason}; cell left {self.safe_state}"
            )
        if self.earlier_attempts:
            text += ". Before that: " + "; ".join(a.describe() for a in self.earlier_attempts)
        return text

    def to_dict(self) -> dict[str, Any]:
        """A JSON-able dict (poses as nested lists)."""

        def grasp(g: Grasp) -> dict[str, Any]:
            return {"pose": np.asarray(g.pose).tolist(), "width": float(g.width)}

        pair = None
        if self.pair is not None:
            pair = {
                "first": grasp(self.pair.first),
                "second": grasp(self.pair.second),
                "quality": float(self.pair.quality),
            }
        return {
            "success": self.success,
            "outcome": self.outcome,
            "failure_stage": self.failure_stage,
            "fault": self.fault,
            "failure_reason": self.failure_reason,
            "safe_state": self.safe_state,
            "pair": pair,
            "pair_index": self.pair_index,
            "assignment": self.assignment,
            "object_lift": self.object_lift,
            "planned_lift": self.planned_lift,
            "grip_widths": self.grip_widths,
            "n_points": self.n_points,
            "n_pairs": self.n_pairs,
            "attempts": self.attempts,
            "earlier_attempts": [
                {
                    "attempt": a.attempt,
                    "failure_stage": a.failure_stage,
                    "fault": a.fault,
                    "failure_reason": a.failure_reason,
                    "safe_state": a.safe_state,
                }
                for a in self.earlier_attempts
            ],
            "rejections": count_by_code(self.rejections),
            "stage_timings": self.stage_timings,
            "robot_timings": self.robot_timings,
            "stages": [
                {"name": s.name, "ok": s.ok, "wall_time": s.wall_time, "robot_time": s.robot_time, "detail": s.detail}
                for s in self.stages
            ],
            "events": list(self.events),
        }
