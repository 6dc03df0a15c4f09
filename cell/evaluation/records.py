"""One benchmark result per (object, method, condition), and the resumable JSONL file they go to.

A run appends each record as one JSON line as soon as it is scored; a later run with the
same settings reads the file back and skips what it holds (`EvalRecord.key`). A line a
killed run left half-written is skipped when read.
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class EvalRecord:
    """One (object, method, condition) result. Success and diversity in [%], time in [s].

    n_pairs: ranked pairs the method returned; n_requested: how many it was asked for
    (the buckets are cut from this; missing ranks count as failures, reason
    "missing_rank"). privileged: the method read the true mesh or centre of mass (the
    `oracle`). cube_hits / cube_drops: in the disturbance condition, trials whose cube
    touched the object / trials that lasted until it could have landed.
    """

    object: str
    family: str
    method: str
    condition: str
    n_pairs: int
    n_trials: int
    top1: float
    top30: float
    top50: float
    diversity30: float
    diversity50: float
    seconds: float
    cloud: str  # where the method's input came from ("kinect": the registered two-view cloud)
    reasons: dict[str, int] = field(default_factory=dict)
    settings: str = ""  # EvalSettings.key() (+ ":<checkpoint hash>" for the network)
    n_requested: int = 0
    privileged: bool = False
    cube_hits: int = 0
    cube_drops: int = 0

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, line: str) -> EvalRecord:
        return cls(**json.loads(line))

    @property
    def key(self) -> tuple[str, str, str, str]:
        return (self.object, self.method, self.condition, self.settings)


def read_records(path: Path) -> list[EvalRecord]:
    """Records of a results JSONL file ([] if it does not exist); unreadable lines are skipped
    (a run killed mid-write leaves at most one)."""
    path = Path(path)
    if not path.exists():
        return []
    records = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            records.append(EvalRecord.from_json(line))
        except (json.JSONDecodeError, TypeError):
            continue
    return records


def append_record(path: Path, record: EvalRecord) -> None:
    """Append `record` as one line; a line a killed run left cut stays on its own line (skipped when read)."""
    with Path(path).open("a+b") as f:
        end = f.seek(0, os.SEEK_END)
        if end:
            f.seek(end - 1)
            if f.read(1) != b"\n":
                f.write(b"\n")
        f.write((record.to_json() + "\n").encode())
        f.flush()
