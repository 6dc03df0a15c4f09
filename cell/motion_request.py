"""What the routine is about to command, handed to the operator's confirm callback.

The library never asks anyone itself: `PickLiftRoutine(confirm=...)` takes a callable
`(MotionRequest) -> bool`, and `cell run` (the CLI layer) shows the request and asks
(or `--yes` answers for the operator). A refusal stops the routine with nothing sent.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from cell.stages import Stage

if TYPE_CHECKING:
    from cell.report import Artifacts


@dataclass(frozen=True)
class MotionRequest:
    """One go-ahead the routine needs.

    stage: the stage about to command ("home": the homing move and the grippers'
        activation and opening; "approach": the whole pick-lift plan).
    summary: one line saying what will move. details: more lines (per arm, per grasp).
    duration: [s] of arm motion asked for (0 when only the grippers move).
    artifacts: for "approach", the cloud, candidates and plan (`cell.report.Artifacts`), so
        the caller can write the preview before asking; None for "home".
    """

    stage: Stage
    summary: str
    details: tuple[str, ...] = ()
    duration: float = 0.0
    artifacts: Artifacts | None = field(default=None, repr=False, compare=False)

    def describe(self) -> str:
        """The request as text: the summary, then the details indented."""
        return "\n".join([self.summary, *(f"  {line}" for line in self.details)])


Confirm = Callable[[MotionRequest], bool]
"""The operator's go-ahead: True to proceed, False to stop with nothing sent."""
