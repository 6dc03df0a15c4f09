"""Bimanual Pair Matcher against a brute-force search, contact finding, invalid grasps."""

import numpy as np
import pytest
import trimesh

from grasping.grasp_set import GraspSet
from grasping.gripper_collision import ObjectCollisionModel, grippers_collide_fcl
from grasping.pair_matcher import BimanualPairMatcher, find_contacts
from grasping.quality import bimanual_quality
from grasping.sampler import sample_antipodal
from robots import robotiq_2f140 as gripper


@pytest.fixture(scope="module")
def board() -> trimesh.Trimesh:
    return trimesh.creation.box((0.36, 0.24, 0.06))


@pytest.fixture(scope="module")
def grasps(board) -> GraspSet:
    found = sample_antipodal(board, 26, np.random.default_rng(2)).grasps
    floating = np.eye(4)
    floating[:3, 3] = (0.0, 0.0, 0.5)  # nothing between its fingers
    buried = np.eye(4)  # palm inside the board
    return GraspSet.concatenate([found, GraspSet(np.stack([floating, buried]), np.array([0.08, 0.08]))])


def test_contacts_found_by_ray_casting_match_the_sampler(board):
    found = sample_antipodal(board, 20, np.random.default_rng(1))
    contacts = find_contacts(ObjectCollisionModel(board), found.grasps)
    assert contacts.valid.all()
    assert np.allclose(contacts.points, found.contacts, atol=1e-5)
    assert np.allclose(contacts.normals, found.normals, atol=1e-6)


def test_matcher_equals_brute_force(board, grasps):
    matcher = BimanualPairMatcher(board, np.zeros(3), min_distance=0.06)
    result = matcher.match(grasps)
    model = ObjectCollisionModel(board)
    contacts = find_contacts(model, grasps)
    K = len(grasps)
    usable = [
        bool(contacts.valid[k]) and not model.gripper_collides(grasps.poses[[k]], grasps.widths[[k]])[0]
        for k in range(K)
    ]
    assert usable[-2:] == [False, False]  # the floating and the buried grasp
    best = np.full(K, -np.inf)
    partner = np.full(K, -1)
    n_collisions = 0
    for a in range(K):
        for b in range(K):
            if a == b or not (usable[a] and usable[b]):
                continue
            if np.linalg.norm(grasps.centers[a] - grasps.centers[b]) < 0.06:
                continue
            if grippers_collide_fcl(grasps.poses[a], grasps.widths[a], grasps.poses[b], grasps.widths[b]):
                n_collisions += 1
                continue
            pts = np.concatenate([contacts.points[a], contacts.points[b]])[None]
            nrm = np.concatenate([contacts.normals[a], contacts.normals[b]])[None]
            q = bimanual_quality(pts, nrm, np.zeros(3), torque_scale=matcher.torque_scale).quality[0]
            if q > best[a] + 1e-12:
                best[a], partner[a] = q, b
    assert n_collisions > 0  # the case exercises the gripper-gripper test
    assert np.array_equal(result.valid, partner >= 0)
    assert np.allclose(result.quality[result.valid], best[partner >= 0])
    # ties aside, the same partner
    same = result.partner == partner
    assert same.mean() > 0.9
    assert np.allclose(result.quality, 0.5 * result.fc + 0.4 * result.dex + 0.1 * result.torque)


def test_pairs_closer_than_the_minimum_distance_are_dropped(board, grasps):
    scores = BimanualPairMatcher(board, np.zeros(3), min_distance=0.2).score_pairs(grasps)
    distance = np.linalg.norm(grasps.centers[scores.i] - grasps.centers[scores.j], axis=1)
    assert len(distance) > 0 and distance.min() >= 0.2
    assert np.all(scores.i < scores.j)


def test_no_grasps_no_pairs(board):
    result = BimanualPairMatcher(board, np.zeros(3)).match(GraspSet.empty())
    assert len(result.partner) == 0


def test_a_grasp_whose_fingers_do_not_both_reach_the_surface_is_invalid(board):
    model = ObjectCollisionModel(board)
    down = np.diag([1.0, -1.0, -1.0, 1.0])  # approach along -z, closing along x
    across = down.copy()
    across[:3, 3] = (0.18, 0.0, gripper.GRASP_DEPTH)  # centre on the board's +x edge face
    narrow = down.copy()
    narrow[:3, 3] = (0.0, 0.0, gripper.GRASP_DEPTH)  # pads start inside the 0.36 m board
    edge = down.copy()
    edge[:3, 3] = (0.15, 0.0, 0.03 + gripper.GRASP_DEPTH - 0.01)  # only the left pad meets the board
    grasps = GraspSet(np.stack([across, narrow, edge]), np.array([0.1, 0.1, 0.1]))
    contacts = find_contacts(model, grasps)
    assert contacts.valid.tolist() == [False, False, False]
    # turned so that it closes across the 6 cm thickness, the same spot is valid
    side = np.eye(4)
    side[:3, :3] = np.column_stack([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # x up, z towards -x
    side[:3, 3] = (0.18 + gripper.GRASP_DEPTH - 0.02, 0.0, 0.0)
    ok = find_contacts(model, GraspSet(side[None], np.array([0.08])))
    assert ok.valid[0]
    assert np.allclose(np.sort(ok.points[0, :, 2]), [-0.03, 0.03], atol=1e-6)
