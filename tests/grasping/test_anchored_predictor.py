"""Inference with the anchored heads: pairs chosen among the proposals, in the caller's frame."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from grasping.model import build_model
from grasping.pair_selection import PairSelection, balance_offsets, rank_pairs
from grasping.predictor import GraspPredictor
from robots import robotiq_2f140 as gripper
from spatial import pose, yaw_rotation
from tests.grasping.synthetic_board import board_object
from tests.grasping.tiny_models import TINY_ANCHORED

TINY = TINY_ANCHORED
LOOSE = PairSelection(
    max_grasps=64, min_score=0.0, max_pairs_per_grasp=4, cloud_margin=None
)  # random weights: every gripper holds points


@pytest.fixture(scope="module")
def predictor() -> GraspPredictor:
    torch.manual_seed(0)
    return GraspPredictor(build_model(TINY), selection=LOOSE, width_margin=0.0)


@pytest.fixture(scope="module")
def cloud() -> np.ndarray:
    return board_object(0).cloud


def test_every_pair_is_exactly_two_of_the_proposals(predictor, cloud):
    p = predictor.predict_arrays(cloud)
    assert len(p.pair_poses) > 0
    for pair, widths in zip(p.pair_poses, p.pair_widths):
        for T_single, width in zip(pair, widths):
            match = np.abs(p.single_poses - T_single).max(axis=(1, 2)) < 1e-9
            assert match.any() and np.isclose(p.single_widths[match][0], width)


def test_pairs_are_ranked_far_apart_and_capped_per_grasp(predictor, cloud):
    candidates = predictor.predict_candidates(cloud)
    assert np.all(np.diff(candidates.quality) <= 0)
    centres = candidates.poses[:, :, :3, 3] + 0.04 * candidates.poses[:, :, :3, 2]
    assert np.all(np.linalg.norm(centres[:, 0] - centres[:, 1], axis=1) >= LOOSE.min_distance - 0.01)
    _grasps, counts = np.unique(np.round(candidates.poses[:, :, :3, 3].reshape(-1, 3), 9), axis=0, return_counts=True)
    assert counts.max() <= LOOSE.max_pairs_per_grasp
    assert len(predictor.predict_candidates(cloud, n_pairs=3)) == 3


def test_predictions_move_with_a_moved_cloud(predictor, cloud):
    a = predictor.predict_candidates(cloud)
    T = pose(yaw_rotation(1.1), [0.2, -0.15, 0.0])
    b = predictor.predict_candidates(cloud @ T[:3, :3].T + T[:3, 3])
    assert len(a) == len(b)
    np.testing.assert_allclose(b.poses, T @ a.poses, atol=1e-4)
    np.testing.assert_allclose(b.quality, a.quality, atol=1e-5)


def test_an_arm_filter_removes_pairs_no_assignment_can_execute(predictor, cloud):
    everything = predictor.predict_candidates(cloud)

    def only_positive_x_for_arm_0(poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
        x = poses[:, 0, 3]
        return np.stack([x > np.median(x), x <= np.median(x)], axis=1)

    filtered = predictor.predict_candidates(cloud, arm_filter=only_positive_x_for_arm_0)
    x = filtered.poses[:, :, 0, 3]
    split = np.median(predictor.predict_arrays(cloud).single_poses[:, 0, 3])
    assert len(filtered) > 0 and len(filtered) <= len(everything)
    assert np.all((x[:, 0] > split) != (x[:, 1] > split))  # one grasp on each arm's side


def test_width_margin_opens_every_grasp_and_keeps_its_pose(cloud):
    torch.manual_seed(0)
    model = build_model(TINY)
    tight = GraspPredictor(model, selection=LOOSE, width_margin=0.0).predict_candidates(cloud)
    wide = GraspPredictor(model, selection=LOOSE, width_margin=0.005).predict_candidates(cloud)
    np.testing.assert_allclose(wide.poses, tight.poses)
    assert np.all(wide.widths >= tight.widths) and np.all(wide.widths <= tight.widths + 0.01 + 1e-12)


def test_rank_pairs_caps_each_grasp():
    i = np.array([0, 0, 0, 1, 2])
    j = np.array([1, 2, 3, 2, 3])
    score = np.array([0.9, 0.8, 0.7, 0.6, 0.5])
    assert rank_pairs(i, j, score, 10, 2, fill=False).tolist() == [0, 1, 3]  # grasp 0 is in two better pairs at (0, 3)
    assert rank_pairs(i, j, score, 10, 2).tolist() == [0, 1, 3, 2, 4]  # the held-back pairs fill the ranks asked
    assert rank_pairs(i, j, score, 4, 2).tolist() == [0, 1, 3, 2]


def test_no_chosen_gripper_starts_with_an_observed_point_inside(cloud):
    """The cloud check drops every proposal whose gripper boxes (grown by `cloud_margin`, the
    fingers' also by `finger_clearance`) hold an observed point; random weights put most
    grippers into the board."""
    from dataclasses import replace

    from grasping.cloud_sampler import points_in_gripper

    torch.manual_seed(0)
    model = build_model(TINY)
    margin = -0.01  # boxes shrunk by 1 cm: some random grasps pass
    found = {}
    for check in (None, margin):
        c = GraspPredictor(model, selection=replace(LOOSE, cloud_margin=check), width_margin=0.0).predict_candidates(
            cloud
        )
        poses, widths = c.poses.reshape(-1, 4, 4), c.widths.reshape(-1)
        found[check] = c, points_in_gripper(cloud, poses, widths, margin, finger_clearance=LOOSE.finger_clearance)
    _, hit = found[None]
    assert hit.mean() > 0.3  # without the check, many chosen grippers start in the board
    checked, hit = found[margin]
    assert len(checked) > 10 and not hit.any()  # nor has any an observed point behind or beside a finger


def test_a_turn_about_the_closing_axis_keeps_the_contacts():
    from grasping.predictor import turn_angles, turned_about_closing
    from robots import robotiq_2f140 as gripper

    T = pose(yaw_rotation(0.7), [0.1, -0.2, 0.3])
    angles = turn_angles(8)
    assert np.allclose(np.abs(np.rad2deg(angles)), [45, 45, 90, 90, 135, 135, 180])  # nearest first
    turned = turned_about_closing(T[None], angles)[0]
    centre = T[:3, 3] + gripper.GRASP_DEPTH * T[:3, 2]
    np.testing.assert_allclose(
        turned[:, :3, 3] + gripper.GRASP_DEPTH * turned[:, :3, 2], np.tile(centre, (7, 1)), atol=1e-12
    )
    np.testing.assert_allclose(turned[:, :3, 0], np.tile(T[:3, 0], (7, 1)), atol=1e-12)  # the same closing axis
    np.testing.assert_allclose(turned[-1, :3, 2], -T[:3, 2], atol=1e-12)  # half a turn: from the other side
    assert len(turn_angles(1)) == 0


def test_proposals_an_arm_filter_refuses_are_tried_turned(cloud):
    """An arm filter that takes only grasps from nearly straight above: turned proposals pass
    it where the network's own do not, so more pairs are found, every grasp from above."""
    from dataclasses import replace

    def from_above(poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
        return np.repeat((poses[:, 2, 2] < -0.9)[:, None], 2, axis=1)

    torch.manual_seed(0)
    model = build_model(TINY)
    found = {}
    for turns in (1, 8):
        always = replace(LOOSE, turns=turns, turn_below_pairs=10**9)
        predictor = GraspPredictor(model, selection=always, width_margin=0.0)
        found[turns] = predictor.predict_candidates(cloud, arm_filter=from_above)
    assert len(found[8]) > 2 * max(1, len(found[1]))
    assert np.all(found[8].poses[:, :, 2, 2] < -0.9)
    # by default only when the proposals as predicted give few pairs: none is from above here
    predictor = GraspPredictor(model, selection=replace(LOOSE, turns=8), width_margin=0.0)
    assert len(found[1]) == 0
    fallback = predictor.predict_candidates(cloud, arm_filter=from_above)
    np.testing.assert_array_equal(fallback.poses, found[8].poses)
    as_predicted = GraspPredictor(model, selection=replace(LOOSE, turns=1), width_margin=0.0)
    unfiltered = predictor.predict_candidates(cloud)
    assert len(unfiltered) and np.array_equal(unfiltered.poses, as_predicted.predict_candidates(cloud).poses)


def test_a_refused_proposal_keeps_the_nearest_turn_that_passes(cloud):
    """Each grasp a turn rescued is its proposal turned by the smallest of the default turns
    the arm filter takes (the same contacts, the least change of approach)."""
    from dataclasses import replace

    from grasping.predictor import turn_angles, turned_about_closing
    from robots import robotiq_2f140 as gripper

    def from_above(poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
        return np.repeat((poses[:, 2, 2] < -0.9)[:, None], 2, axis=1)

    torch.manual_seed(0)
    model = build_model(TINY)
    selection = replace(LOOSE, turn_below_pairs=10**9)
    predictor = GraspPredictor(model, selection=selection, width_margin=0.0)
    proposals = predictor.predict_arrays(cloud).single_poses
    kept = predictor.predict_candidates(cloud, arm_filter=from_above).poses.reshape(-1, 4, 4)
    angles = turn_angles(selection.turns)
    assert np.rad2deg(np.abs(angles)).min() < 45  # finer than the labels' eight turns
    centres = proposals[:, :3, 3] + gripper.GRASP_DEPTH * proposals[:, :3, 2]
    rescued = 0
    for T in kept:
        same_contacts = np.abs(proposals[:, :3, 0] - T[:3, 0]).max(axis=1) < 1e-6
        same_contacts &= np.linalg.norm(centres - (T[:3, 3] + gripper.GRASP_DEPTH * T[:3, 2]), axis=1) < 1e-6
        proposal = proposals[np.flatnonzero(same_contacts)[0]]
        if np.allclose(proposal, T, atol=1e-6):
            continue
        rescued += 1
        turns = turned_about_closing(proposal[None], angles)[0]
        first_passing = np.flatnonzero(turns[:, 2, 2] < -0.9)[0]
        np.testing.assert_allclose(T, turns[first_passing], atol=1e-6)
    assert rescued > 0


def test_where_few_pairs_pass_the_usable_proposals_also_come_turned_as_copies(cloud):
    """A copy keeps its proposal's contacts and comes from another approach the filter takes;
    without copies every kept grasp is a proposal or the turn of a refused one."""
    from dataclasses import replace

    from robots import robotiq_2f140 as gripper

    torch.manual_seed(0)
    model = build_model(TINY)
    proposals = GraspPredictor(model, selection=LOOSE, width_margin=0.0).predict_arrays(cloud).single_poses
    centres = proposals[:, :3, 3] + gripper.GRASP_DEPTH * proposals[:, :3, 2]
    lowest = np.median(proposals[:, 2, 2])  # half the proposals pass as predicted

    def steep(poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
        return np.repeat((poses[:, 2, 2] < lowest)[:, None], 2, axis=1)

    def copies(selection: PairSelection) -> tuple[int, int]:
        predictor = GraspPredictor(model, selection=selection, width_margin=0.0)
        kept = predictor.predict_candidates(cloud, arm_filter=steep).poses.reshape(-1, 4, 4)
        n_copies = 0
        for T in kept:
            same_contacts = np.abs(proposals[:, :3, 0] - T[:3, 0]).max(axis=1) < 1e-6
            same_contacts &= np.linalg.norm(centres - (T[:3, 3] + gripper.GRASP_DEPTH * T[:3, 2]), axis=1) < 1e-6
            proposal = proposals[np.flatnonzero(same_contacts)[0]]
            assert T[2, 2] < lowest
            n_copies += proposal[2, 2] < lowest and not np.allclose(proposal, T, atol=1e-6)
        return n_copies, len(kept) // 2

    with_copies, n_pairs = copies(replace(LOOSE, copy_below_pairs=10**9))
    assert with_copies > 0
    without, fewer_pairs = copies(replace(LOOSE, copy_below_pairs=0))
    assert without == 0 and fewer_pairs < n_pairs


def test_the_balance_offset_is_the_centroid_s_horizontal_distance_from_the_grasp_line():
    down = np.diag([1.0, -1.0, -1.0, 1.0])  # approach straight down: the pad is below the origin
    pair = np.stack([down, down])
    pair[:, :3, 3] = [[-0.3, 0.0, 0.5], [0.3, 0.0, 0.5]]
    sideways = pair.copy()
    sideways[1, :3, :3] = [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]  # approach along +y
    same_spot = np.stack([down, down])
    same_spot[:, :3, 3] = [0.0, 0.0, 0.5]
    offsets = balance_offsets(np.stack([pair, sideways, same_spot]), np.array([0.1, 0.2, 0.0]))
    pad = gripper.GRASP_DEPTH  # the sideways grasp's pad is this far along +y: the line runs (-0.3, 0) -> (0.3, pad)
    line = abs(0.6 * 0.2 - pad * 0.4) / np.hypot(0.6, pad)
    np.testing.assert_allclose(offsets, [0.2, line, np.hypot(0.1, 0.2)], atol=1e-12)
