"""Means over objects per (condition, method), and the paper's table as markdown."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from cell.evaluation.methods import METHODS
from cell.evaluation.records import EvalRecord

PRIVILEGED_MARK = "†"
PRIVILEGED_NOTE = f"{PRIVILEGED_MARK} privileged: reads the true mesh and centre of mass (no real cell has them)."


@dataclass(frozen=True)
class MethodSummary:
    """Mean over objects of one method under one condition ([%], [s]).

    n_pairs: mean ranked pairs returned per object, of `n_requested` asked for.
    cube_hit_rate: [%] of the disturbed trials that lasted long enough whose cube touched
    the object (NaN without disturbance).
    """

    method: str
    condition: str
    n_objects: int
    top1: float
    top30: float
    top50: float
    diversity30: float
    diversity50: float
    seconds: float
    n_trials: int
    n_pairs: float = math.nan
    n_requested: int = 0
    privileged: bool = False
    cube_hit_rate: float = math.nan


def _mean(records: Sequence[EvalRecord], name: str) -> float:
    values = np.array([getattr(r, name) for r in records], dtype=np.float64)
    values = values[np.isfinite(values)]
    return float(values.mean()) if len(values) else math.nan


def cube_hit_rate(records: Sequence[EvalRecord]) -> float:
    """[%] of the records' cube drops that hit the object (NaN if none dropped)."""
    drops = sum(r.cube_drops for r in records)
    return 100.0 * sum(r.cube_hits for r in records) / drops if drops else math.nan


def summarize(records: Sequence[EvalRecord]) -> list[MethodSummary]:
    """Per (condition, method) means over objects, in `METHODS` order then others."""
    groups: dict[tuple[str, str], list[EvalRecord]] = {}
    for r in records:
        groups.setdefault((r.condition, r.method), []).append(r)
    order = {m: i for i, m in enumerate(METHODS)}
    out = []
    for (condition, method), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 99), kv[0][1])):
        out.append(
            MethodSummary(
                method, condition, len(rs), _mean(rs, "top1"), _mean(rs, "top30"), _mean(rs, "top50"),
                _mean(rs, "diversity30"), _mean(rs, "diversity50"), _mean(rs, "seconds"),
                int(sum(r.n_trials for r in rs)), _mean(rs, "n_pairs"), max(r.n_requested for r in rs),
                any(r.privileged for r in rs), cube_hit_rate(rs),
            )
        )  # fmt: skip
    return out


def markdown_table(summaries: Sequence[MethodSummary], note: str = "") -> str:
    """The paper's table, one block per condition, as markdown; privileged rows marked."""
    lines: list[str] = []
    for condition in sorted({s.condition for s in summaries}):
        rows = [s for s in summaries if s.condition == condition]
        lines += [
            f"**{condition}**",
            "",
            "| Method | Top 1% | Top 30% | Top 50% | Div. Top 30% | Div. Top 50% | Time (s) | objects | pairs | trials |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for s in rows:
            name = f"{s.method} {PRIVILEGED_MARK}" if s.privileged else s.method
            lines.append(
                f"| {name} | {s.top1:.2f} | {s.top30:.2f} | {s.top50:.2f} | {s.diversity30:.2f} | "
                f"{s.diversity50:.2f} | {s.seconds:.3f} | {s.n_objects} | {s.n_pairs:.0f}/{s.n_requested} | {s.n_trials} |"
            )
        lines.append("")
        hits = [s.cube_hit_rate for s in rows if np.isfinite(s.cube_hit_rate)]
        if hits:
            per_method = ", ".join(f"{s.method} {s.cube_hit_rate:.1f}%" for s in rows if np.isfinite(s.cube_hit_rate))
            lines += [f"Cube hit rate (disturbed trials that lasted until it landed): {per_method}.", ""]
    if any(s.privileged for s in summaries):
        lines.append(PRIVILEGED_NOTE)
    if note:
        lines.append(note)
    return "\n".join(lines)
