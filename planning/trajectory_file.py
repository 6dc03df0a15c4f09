"""A timed pick-lift plan as a file: JSON, or CSV for a spreadsheet (chosen by the suffix).

What is written (the README's "Trajectory files" section is the reference):

- both arms' samples on the plan's fixed-rate clock: t [s], q [rad], qd [rad/s],
  qdd [rad/s^2] of the 12 joints (left then right, `JOINT_NAMES_12`), and each
  gripper's commanded opening [m] (what the collision checks assumed);
- the segments (name, t0, t1 [s]), the gripper commands (t, arm, action, width, force),
  the pair (both grasp poses and widths, its quality), its row among the candidates,
  its index in the grasp source's output and which arm takes which grasp;
- the cell it was planned for: the cell file's path and a hash of its layout (table and
  arms: what a plan's validity depends on; cameras and the [hardware] table are left
  out, so the planning and the running copy of one cell agree).

Floats are written in their shortest exact form, so reading a file gives back the very
samples that were written.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from grasping.errors import GraspingError
from grasping.grasp import BimanualGrasp, Grasp
from planning.errors import TrajectoryFileError
from planning.inputs import cell_config_of
from planning.pick_lift_plan import ARMS, GripperCommand, PickLiftPlan, Segment
from planning.validation import JOINT_NAMES_12
from robots.cell_config import CellConfig
from robots.cell_model import CellModel

FORMAT = "bigrasp-cell-trajectory"
VERSION = 1
SUFFIXES = (".json", ".csv")
_SAMPLES = ("q", "qd", "qdd")


@dataclass(frozen=True)
class CellStamp:
    """The cell a plan was made for: its file and the hash of its layout (`layout_hash`)."""

    path: str
    layout_sha256: str


@dataclass(frozen=True)
class SavedPlan:
    """A plan read back from a file, and the cell it was planned for."""

    plan: PickLiftPlan
    cell: CellStamp
    rate: float  # [Hz] of the samples

    def same_cell(self, cell: CellModel | CellConfig) -> bool:
        """Whether `cell` has the layout the plan was made for."""
        return layout_hash(cell) == self.cell.layout_sha256


def layout_hash(cell: CellModel | CellConfig) -> str:
    """SHA-256 (hex) of the cell's table and arms (base poses, homes, grippers)."""
    config = cell_config_of(cell)
    layout = {
        "table": [list(config.table.size), config.table.height, config.table.thickness],
        "arms": [
            {
                "name": a.name,
                "T_world_base": np.asarray(a.T_world_base).tolist(),
                "home": np.asarray(a.home).tolist(),
                "gripper": a.gripper,
            }
            for a in config.arms
        ],
    }
    return hashlib.sha256(json.dumps(layout, sort_keys=True).encode()).hexdigest()


def cell_stamp(cell: CellModel | CellConfig) -> CellStamp:
    config = cell_config_of(cell)
    return CellStamp(config.source, layout_hash(config))


# -- writing ---------------------------------------------------------------------------


def _suffix(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise TrajectoryFileError(f"a trajectory file ends in {' or '.join(SUFFIXES)}, got {str(path)!r}")
    return suffix


def _grasp(grasp: Grasp) -> dict[str, Any]:
    return {"pose": grasp.pose.tolist(), "width": grasp.width}


def _metadata(plan: PickLiftPlan, stamp: CellStamp) -> dict[str, Any]:
    """Everything but the samples, JSON-able."""
    return {
        "format": FORMAT,
        "version": VERSION,
        "cell": {"path": stamp.path, "layout_sha256": stamp.layout_sha256},
        "rate_hz": float(1.0 / np.median(np.diff(plan.t))),
        "joint_names": list(JOINT_NAMES_12),
        "segments": [{"name": s.name, "t0": s.t0, "t1": s.t1} for s in plan.segments],
        "gripper_commands": [
            {"t": c.t, "arm": c.arm, "action": c.action, "width": c.width, "force": c.force}
            for c in plan.gripper_commands
        ],
        "pair": {"first": _grasp(plan.pair.first), "second": _grasp(plan.pair.second), "quality": plan.pair.quality},
        "pair_index": plan.pair_index,
        "origin": plan.origin,
        "assignment": dict(plan.assignment),
    }


def _csv_header() -> list[str]:
    columns = ["t", "segment"]
    for name in _SAMPLES:
        columns += [f"{name}_{joint}" for joint in JOINT_NAMES_12]
    return columns + [f"width_{arm}" for arm in ARMS]


def _segment_names(plan: PickLiftPlan) -> list[str]:
    """The segment of every sample (a boundary sample goes to the later segment)."""
    starts = np.array([s.t0 for s in plan.segments])
    index = np.clip(np.searchsorted(starts, plan.t + 1e-9, side="right") - 1, 0, len(starts) - 1)
    return [plan.segments[i].name for i in index]


def write_trajectory(path: str | Path, plan: PickLiftPlan, cell: CellModel | CellConfig) -> Path:
    """Write `plan` (planned for `cell`) to `path`: JSON, or CSV when it ends in .csv."""
    path = Path(path)
    suffix = _suffix(path)
    meta = _metadata(plan, cell_stamp(cell))
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".json":
        samples = {
            "t": plan.t.tolist(),
            **{k: getattr(plan, k).tolist() for k in _SAMPLES},
            "widths": plan.widths.tolist(),
        }
        path.write_text(json.dumps({**meta, **samples}, indent=1))
        return path
    out = io.StringIO()
    for key, value in meta.items():
        out.write(f"# {key}: {json.dumps(value)}\n")
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(_csv_header())
    values = np.hstack([plan.t[:, None], plan.q, plan.qd, plan.qdd, plan.widths])
    for name, row in zip(_segment_names(plan), values):
        writer.writerow([repr(float(row[0])), name, *(repr(float(v)) for v in row[1:])])
    path.write_text(out.getvalue())
    return path


# -- reading ---------------------------------------------------------------------------


def _read_csv(path: Path, text: str) -> dict[str, Any]:
    meta: dict[str, Any] = {}
    lines = text.splitlines()
    body = 0
    for body, line in enumerate(lines):
        if not line.startswith("#"):
            break
        key, _, value = line[1:].partition(":")
        try:
            meta[key.strip()] = json.loads(value)
        except json.JSONDecodeError as error:
            raise TrajectoryFileError(
                f"{path}: header line {body + 1} ({key.strip()!r}) is not JSON: {error}"
            ) from None
    rows = list(csv.reader(lines[body:]))
    if not rows or rows[0] != _csv_header():
        raise TrajectoryFileError(
            f"{path}: the column header must be {','.join(_csv_header()[:4])},... (see the README)"
        )
    try:
        values = np.array([[float(row[0])] + [float(v) for v in row[2:]] for row in rows[1:] if row], dtype=np.float64)
    except (ValueError, IndexError) as error:
        raise TrajectoryFileError(f"{path}: a sample row is not numbers: {error}") from None
    n = len(JOINT_NAMES_12)
    if values.ndim != 2 or values.shape[1] != 1 + 3 * n + 2:
        raise TrajectoryFileError(f"{path}: every sample row needs {3 + 3 * n} columns")
    meta.update(t=values[:, 0], q=values[:, 1 : 1 + n], qd=values[:, 1 + n : 1 + 2 * n],
                qdd=values[:, 1 + 2 * n : 1 + 3 * n], widths=values[:, 1 + 3 * n :])  # fmt: skip
    return meta


def _array(doc: dict[str, Any], key: str, shape: tuple[int, ...], path: Path) -> np.ndarray:
    try:
        value = np.asarray(doc[key], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as error:
        raise TrajectoryFileError(f"{path}: {key!r} is missing or not numbers ({error})") from None
    if value.shape != shape:
        raise TrajectoryFileError(f"{path}: {key!r} must have shape {shape}, got {value.shape}")
    return value


def read_trajectory(path: str | Path) -> SavedPlan:
    """The plan written by `write_trajectory` (JSON or CSV, by the suffix)."""
    path = Path(path)
    suffix = _suffix(path)
    if not path.is_file():
        raise TrajectoryFileError(f"trajectory file {str(path)!r} does not exist")
    text = path.read_text()
    if suffix == ".csv":
        doc = _read_csv(path, text)
    else:
        try:
            doc = json.loads(text)
        except json.JSONDecodeError as error:
            raise TrajectoryFileError(f"{path} is not JSON: {error}") from None
    if doc.get("format") != FORMAT or doc.get("version") != VERSION:
        raise TrajectoryFileError(
            f"{path} is not a {FORMAT} file of version {VERSION} (format {doc.get('format')!r}, version {doc.get('version')!r})"
        )
    t = _array(doc, "t", (len(doc.get("t", [])),), path)
    T, n = len(t), len(JOINT_NAMES_12)
    try:
        first, second = (
            Grasp(np.asarray(doc["pair"][k]["pose"]), doc["pair"][k]["width"]) for k in ("first", "second")
        )
        pair = BimanualGrasp(first, second, float(doc["pair"]["quality"]))
        plan = PickLiftPlan(
            t=t,
            q=_array(doc, "q", (T, n), path),
            qd=_array(doc, "qd", (T, n), path),
            qdd=_array(doc, "qdd", (T, n), path),
            segments=tuple(Segment(s["name"], float(s["t0"]), float(s["t1"])) for s in doc["segments"]),
            gripper_commands=tuple(
                GripperCommand(float(c["t"]), c["arm"], c["action"], float(c["width"]), float(c["force"]))
                for c in doc["gripper_commands"]
            ),
            pair=pair,
            pair_index=int(doc["pair_index"]),
            assignment={str(k): str(v) for k, v in doc["assignment"].items()},
            widths=_array(doc, "widths", (T, 2), path),
            origin=None if doc.get("origin") is None else int(doc["origin"]),
        )
        stamp = CellStamp(str(doc["cell"]["path"]), str(doc["cell"]["layout_sha256"]))
        rate = float(doc["rate_hz"])
    except (KeyError, TypeError, ValueError, GraspingError) as error:
        raise TrajectoryFileError(
            f"{path}: a field is missing or malformed ({type(error).__name__}: {error})"
        ) from None
    return SavedPlan(plan, stamp, rate)
