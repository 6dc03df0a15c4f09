"""Trajectory files: a plan written as JSON or CSV reads back to the very same samples."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from planning.errors import TrajectoryFileError
from planning.trajectory_file import layout_hash, read_trajectory, write_trajectory


@pytest.mark.parametrize("suffix", [".json", ".csv"])
def test_a_plan_round_trips_exactly(cell, box_plan, tmp_path, suffix):
    path = write_trajectory(tmp_path / f"plan{suffix}", box_plan, cell)
    saved = read_trajectory(path)
    plan = saved.plan
    for name in ("t", "q", "qd", "qdd", "widths"):
        assert np.array_equal(getattr(plan, name), getattr(box_plan, name)), name  # bit for bit
    assert plan.segments == box_plan.segments and plan.gripper_commands == box_plan.gripper_commands
    assert np.array_equal(plan.pair.first.pose, box_plan.pair.first.pose) and plan.pair.quality == box_plan.pair.quality
    assert (plan.pair_index, plan.origin, plan.assignment) == (
        box_plan.pair_index,
        box_plan.origin,
        box_plan.assignment,
    )
    assert saved.rate == pytest.approx(125.0) and saved.same_cell(cell)
    assert saved.cell.path == cell.config.source


def test_the_csv_is_a_spreadsheet_table_with_one_row_per_sample(cell, box_plan, tmp_path):
    lines = write_trajectory(tmp_path / "plan.csv", box_plan, cell).read_text().splitlines()
    header = next(line for line in lines if not line.startswith("#"))
    columns = header.split(",")
    assert columns[:3] == ["t", "segment", "q_left_shoulder_pan_joint"] and columns[-1] == "width_right"
    assert len(columns) == 2 + 36 + 2
    rows = lines[lines.index(header) + 1 :]
    assert len(rows) == len(box_plan.t) and rows[0].split(",")[1] == "approach_transit"


def test_the_cell_hash_follows_the_layout_only(cell):
    T_world_base = cell.config.arms[1].T_world_base.copy()
    T_world_base[0, 3] += 0.01  # the right arm 1 cm along x
    moved_arm = dataclasses.replace(cell.config.arms[1], T_world_base=T_world_base)
    moved = dataclasses.replace(cell.config, arms=(cell.config.arms[0], moved_arm))
    assert layout_hash(moved) != layout_hash(cell)
    assert layout_hash(dataclasses.replace(cell.config, hardware={"arms": {}}, source="elsewhere.toml")) == layout_hash(
        cell
    )


def test_bad_files_are_refused_with_the_reason(cell, box_plan, tmp_path):
    with pytest.raises(TrajectoryFileError, match=r"\.json or \.csv"):
        write_trajectory(tmp_path / "plan.txt", box_plan, cell)
    with pytest.raises(TrajectoryFileError, match="does not exist"):
        read_trajectory(tmp_path / "missing.json")
    path = write_trajectory(tmp_path / "plan.json", box_plan, cell)
    doc = json.loads(path.read_text())
    doc["q"] = doc["q"][:-1]
    path.write_text(json.dumps(doc))
    with pytest.raises(TrajectoryFileError, match="'q' must have shape"):
        read_trajectory(path)
    doc["format"] = "something-else"
    path.write_text(json.dumps(doc))
    with pytest.raises(TrajectoryFileError, match="not a bigrasp-cell-trajectory file"):
        read_trajectory(path)
