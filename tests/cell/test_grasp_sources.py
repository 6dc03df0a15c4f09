"""Every grasp source filters with the planner's own deployability rules and constants."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh

import grasping
from cell.grasp_sources import AnalyticGraspSource, ModelGraspSource, OracleGraspSource
from grasping.candidates import GraspCandidates
from planning import NoFeasiblePairError, PlannerOptions, RejectionCode, plan_pick_lift
from planning.example_scenes import BOX_CENTER, BOX_HALF, box_cloud, side_pair
from robots import load_cell
from tests.cell.fixed_predictor import FixedPredictor

CHANGED = {  # a constant of the filter, and a value no grasp of the box scene passes
    "shoulder_reach": 0.3,
    "max_approach_z": -1.0,
    "table_clearance": 0.5,
    "min_points_between_fingers": 10**6,
}


@pytest.fixture(scope="module")
def scene():
    cell = load_cell()
    points = box_cloud(BOX_CENTER, BOX_HALF, 3000, np.random.default_rng(0))
    box = trimesh.creation.box(extents=2 * BOX_HALF)
    box.apply_translation(BOX_CENTER)
    return cell, points, box


def _sources(cell, box, options: PlannerOptions, monkeypatch):
    monkeypatch.setattr(
        grasping,
        "load_model",
        lambda *a, **k: FixedPredictor(GraspCandidates.from_pairs([side_pair()], "bigraspformer")),
    )
    model = ModelGraspSource(refine=False, cell=cell.config, planner_options=options)
    analytic = AnalyticGraspSource(n_grasps=64, n_pairs=64, cell=cell.config, planner_options=options)
    oracle = OracleGraspSource(box, BOX_CENTER, n_grasps=64, n_pairs=64, cell=cell.config, planner_options=options)
    return {"model": model, "analytic": analytic, "oracle": oracle}


@pytest.mark.parametrize("name", list(CHANGED))
def test_a_filter_constant_changed_in_planner_options_changes_every_source(scene, monkeypatch, name):
    cell, points, box = scene
    default = {k: len(s(points)) for k, s in _sources(cell, box, PlannerOptions(), monkeypatch).items()}
    assert all(n > 0 for n in default.values()), default
    options = dataclasses.replace(PlannerOptions(), **{name: CHANGED[name]})
    changed = {k: len(s(points)) for k, s in _sources(cell, box, options, monkeypatch).items()}
    assert changed == {"model": 0, "analytic": 0, "oracle": 0}, (name, default, changed)
    # and the planner, given what the sources passed with the default constants
    with pytest.raises(NoFeasiblePairError) as info:
        plan_pick_lift(cell, GraspCandidates.from_pairs([side_pair()]), points, cell.q_home, options)
    assert all(r.code in (RejectionCode.APPROACH_FROM_BELOW, RejectionCode.BELOW_TABLE, RejectionCode.OUT_OF_REACH,
                          RejectionCode.CLOSES_ON_AIR) for r in info.value.rejections)  # fmt: skip


def test_sources_hand_the_planner_candidates_it_accepts(scene, monkeypatch):
    cell, points, box = scene
    for name, source in _sources(cell, box, PlannerOptions(), monkeypatch).items():
        candidates = source(points)
        assert isinstance(candidates, GraspCandidates) and candidates.source in ("bigraspformer", name), name
        assert np.all(np.diff(candidates.quality) <= 0), name  # best first
