"""`cell plan` takes the cell's own path: on the cloud a dry run saw, with the same seed, it
chooses the pair the dry run planned.

The network's forward pass is replaced at its output by a few analytic pairs of the
simulated tote (the shipped network's refinement alone takes minutes here); everything
after it is the real path on both sides: `ModelGraspSource` (refinement, deployability
filter), `PickLiftOptions.top_k`, the planner with the run's options.
"""

from __future__ import annotations

import json

import numpy as np
import trimesh

import grasping
from cell.cli import main
from cell.dry_run import DryRunSetup, build_scene, dry_run
from cell.grasp_sources import oracle_source_for
from cell.pick_lift import PickLiftOptions
from tests.cell.fixed_predictor import FixedPredictor


def test_cell_plan_chooses_the_pair_the_dry_run_planned(tmp_path, monkeypatch, capsys):
    seed = 0
    scene = build_scene("tote", seed)
    source = oracle_source_for(scene.obj, scene.world.object_pose(), scene.cell.config, seed)
    surface = np.asarray(trimesh.sample.sample_surface(source.mesh_world, 2048, seed=seed)[0])
    pairs = source(surface[surface[:, 2] > 0.005])  # the bottom is not seen
    assert len(pairs) >= 8
    monkeypatch.setattr(grasping, "load_model", lambda *a, **k: FixedPredictor(pairs.top(8)))
    setup = DryRunSetup("tote", seed, grasp_source="model", options=PickLiftOptions(execute=False, seed=seed))
    report, _ = dry_run(setup, scene)
    assert report.outcome == "planned", report.summary()
    cloud = tmp_path / "cloud.npy"
    np.save(cloud, report.artifacts.cloud.points)

    assert main(["plan", "--cloud", str(cloud), "--seed", str(seed), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["n_pairs"] == report.n_pairs and out["pair_index"] == report.pair_index
    assert out["assignment"] == report.assignment
    chosen = report.artifacts.plan
    np.testing.assert_allclose(out["left"]["pose"], chosen.grasp_for("left").pose, atol=1e-6)
    np.testing.assert_allclose(out["right"]["pose"], chosen.grasp_for("right").pose, atol=1e-6)
    assert out["duration_s"] == round(chosen.duration, 4)
