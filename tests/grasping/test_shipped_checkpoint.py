"""The shipped weights grasp: their best pairs lie on labelled grasps of objects made here.

Three procedural objects with seeds no dataset, dry run or benchmark uses stand on the
cell's table; the two simulated Kinects see them (noise on); every observed point is
labelled with the grasps anchored on it (`grasping.dense_labels`, the true mesh). The
shipped network's ten best pairs are compared, grasp by grasp, with the nearest valid
label (symmetric control-point distance, at the width the network predicted, before
the deployment margin).

The bound, 12 mm median: a label is an antipodal, collision-free grasp whose pads open
5 mm beyond its contacts; 12 mm of control-point distance keeps both contacts on the
27 x 50 mm pads and the fingers clear of the surface that the label cleared. Random
weights of the same network land about 45 mm away: the test checks that too, so the
bound has teeth.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from grasping.dense_labels import label_points
from grasping.grasp import control_point_distance, poses_to_control_points
from grasping.gripper_collision import ObjectCollisionModel
from grasping.model import build_model
from grasping.predictor import GraspPredictor, default_checkpoint_path, load_model
from robots.cell_config import load_cell_config
from sim_cell.dataset_generation import GenerationConfig, object_cloud, table_free
from sim_cell.objects import make_object
from sim_cell.placement import random_table_pose

OBJECTS = (("stool", 987_001), ("crate", 987_002), ("bench", 987_003))
BOUND = 0.012  # [m] median distance of the best pairs' grasps to the nearest valid label
TOP_PAIRS = 10


def _label_distances(predictor: GraspPredictor, family: str, seed: int) -> np.ndarray:
    """(2 TOP_PAIRS,) distance [m] of each grasp of the best pairs to the nearest valid label."""
    cell = load_cell_config()
    obj = make_object(family, seed)
    rng = np.random.default_rng(seed)
    T_world_object = random_table_pose(obj, rng, cell)
    cloud, _ = object_cloud(obj, T_world_object, cell, rng, GenerationConfig())
    cloud = cloud.astype(np.float64)
    pairs = predictor.predict_candidates(cloud, TOP_PAIRS)
    widths = np.maximum(pairs.widths.reshape(-1) - 2 * predictor.width_margin, 0.0)
    predicted = poses_to_control_points(pairs.poses.reshape(-1, 4, 4), widths)

    points_object = (cloud - T_world_object[:3, 3]) @ T_world_object[:3, :3]
    labels = label_points(ObjectCollisionModel(obj.mesh), points_object)
    anchors = np.flatnonzero(labels.graspable)
    poses = T_world_object @ labels.grasp_poses(anchors).reshape(-1, 4, 4)
    label_widths = np.repeat(labels.width[anchors], labels.rotations)
    valid = labels.valid[anchors].reshape(-1) & table_free(poses, label_widths)
    labelled = poses_to_control_points(poses[valid], label_widths[valid])
    return control_point_distance(predicted[:, None], labelled[None]).min(axis=1)


def _median_distance(predictor: GraspPredictor) -> float:
    return float(np.median(np.concatenate([_label_distances(predictor, f, s) for f, s in OBJECTS])))


@pytest.mark.skipif(not default_checkpoint_path().is_file(), reason="no shipped checkpoint")
def test_the_shipped_network_s_best_pairs_lie_on_labelled_grasps():
    shipped = load_model()
    assert shipped.anchored, "the shipped weights are the anchored heads"
    assert _median_distance(shipped) <= BOUND
    torch.manual_seed(0)
    assert _median_distance(GraspPredictor(build_model(shipped.model.config))) > 2.5 * BOUND


@pytest.mark.skipif(not default_checkpoint_path().is_file(), reason="no shipped checkpoint")
def test_the_shipped_weights_come_with_the_outcome_ranker_trained_on_their_pairs():
    assert load_model().ranker is not None  # None if the weights changed and the ranker was not trained again
