"""The deployability filter: each rule on a hand-made grasp, agreeing with the planner, vectorised exactly."""

from __future__ import annotations

import dataclasses

import fcl
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp, Grasp
from planning import (
    NoFeasiblePairError,
    PlannerOptions,
    PlanStage,
    RejectionCode,
    deployable_pairs,
    grasp_checks,
    plan_pick_lift,
    select_deployable,
)
from planning.deployability import (
    lowest_corner_z,
    palm_meets_voxels,
    points_between_fingers,
    shoulder_positions,
)
from planning.example_scenes import BOX_CENTER, BOX_HALF, grasp_pose, side_pair
from planning.voxels import voxelize
from robots import robotiq_2f140 as gripper

GOOD = side_pair()
TOP = BOX_CENTER + [0.0, 0.0, BOX_HALF[2]]


def _with_right(grasp: Grasp) -> GraspCandidates:
    """`grasp` paired with the good -y end grasp of the box."""
    return GraspCandidates.from_pairs([BimanualGrasp(grasp, GOOD.second, 0.9)])


# One hand-made pair per rule, and a PlannerOptions that switches that rule off (None: not
# checked with it off: a grasp from below is a policy, and the overlap cannot be switched off).
HAND_MADE = {
    RejectionCode.APPROACH_FROM_BELOW: (
        _with_right(Grasp(grasp_pose(BOX_CENTER + [0.0, 0.1, -0.12], [0, 0.2, 1], [1, 0, 0]), 0.1)),
        None,
    ),
    RejectionCode.BELOW_TABLE: (  # top-down at the panel's +y end, fingertips 3 cm into the table
        _with_right(Grasp(grasp_pose([0.0, 0.3, 0.035], [0, 0, -1], [1, 0, 0]), 0.1)),
        PlannerOptions(table_clearance=-1.0, min_points_between_fingers=0),  # it is beside the panel, too
    ),
    RejectionCode.OUT_OF_REACH: (
        _with_right(Grasp(grasp_pose([0.0, 0.2, 1.6], [0, 0, -1], [1, 0, 0]), 0.1)),
        PlannerOptions(shoulder_reach=10.0, min_points_between_fingers=0),  # up in the air
    ),
    RejectionCode.CLOSES_ON_AIR: (  # the +y end grasp moved 20 cm aside: nothing between the pads
        _with_right(Grasp(grasp_pose(BOX_CENTER + [0.2, BOX_HALF[1], 0.0], [0, -1, 0], [1, 0, 0]), 0.13)),
        PlannerOptions(min_points_between_fingers=0),
    ),
    RejectionCode.PALM_IN_OBJECT: (  # the +y end grasp pushed 8 cm deeper: the palm in the box's end
        _with_right(Grasp(grasp_pose(BOX_CENTER + [0.0, BOX_HALF[1] - 0.08, 0.0], [0, -1, 0], [1, 0, 0]), 0.13)),
        None,
    ),
    RejectionCode.GRIPPERS_OVERLAP: (  # both top-down, 4 cm apart
        GraspCandidates.from_pairs(
            [
                BimanualGrasp(
                    Grasp(grasp_pose(TOP + [0, 0.02, 0], [0, 0, -1], [1, 0, 0]), 0.13),
                    Grasp(grasp_pose(TOP - [0, 0.02, 0], [0, 0, -1], [1, 0, 0]), 0.13),
                    0.9,
                )
            ]
        ),
        None,
    ),
}


@pytest.mark.parametrize("code", list(HAND_MADE), ids=lambda c: c.label)
def test_each_rule_rejects_its_hand_made_pair_as_the_planner_does(cell, box_points, q_home, code):
    candidates, _ = HAND_MADE[code]
    checks = deployable_pairs(candidates, cell, box_points)
    assert not checks.ok[0] and checks.codes[0] == code  # the assignment tried first fails this rule
    with pytest.raises(NoFeasiblePairError) as info:
        plan_pick_lift(cell, candidates, box_points, q_home)
    rejections = info.value.rejections
    assert {r.stage for r in rejections} == {PlanStage.DEPLOYABILITY}
    assert {(r.assignment, r.code) for r in rejections} == {(a, checks.assignment_codes[0, a]) for a in (0, 1)}
    assert rejections[0].assignment == checks.assignment[0] and rejections[0].code == code
    assert all(r.detail for r in rejections)


@pytest.mark.parametrize("code", [c for c, (_, off) in HAND_MADE.items() if off is not None], ids=lambda c: c.label)
def test_with_its_rule_off_the_planner_judges_the_pair_itself(cell, box_points, q_home, code):
    """The filter only says early what the dearer stages would find (the finger rule excepted:
    kinematically a grasp on air is fine, only the cloud tells)."""
    candidates, off = HAND_MADE[code]
    checks = deployable_pairs(candidates, cell, box_points, off)
    assert checks.ok[0]
    fast = dataclasses.replace(off, plan_home=False, time_budget=30.0)
    if code == RejectionCode.CLOSES_ON_AIR:
        assert plan_pick_lift(cell, candidates, box_points, q_home, fast).pair_index == 0
        return
    with pytest.raises(NoFeasiblePairError) as info:
        plan_pick_lift(cell, candidates, box_points, q_home, fast)
    passed = [
        r for r in info.value.rejections if r.assignment == checks.assignment[0]
    ]  # the one the filter let through
    assert len(passed) == 1 and passed[0].stage != PlanStage.DEPLOYABILITY
    expected = {
        RejectionCode.OUT_OF_REACH: RejectionCode.NO_IK,
        RejectionCode.BELOW_TABLE: RejectionCode.TABLE_COLLISION,
    }
    assert passed[0].code == expected[code], str(passed[0])


def test_the_good_pair_passes_with_each_arm_on_its_own_side(cell, box_points):
    checks = deployable_pairs(
        GraspCandidates.from_pairs([GOOD, BimanualGrasp(GOOD.second, GOOD.first, 0.8)]), cell, box_points
    )
    assert checks.ok.tolist() == [True, True]
    assert checks.assignment.tolist() == [0, 1]  # the left arm (+y) takes the +y grasp
    crossed = RejectionCode.OUT_OF_REACH  # an arm does not reach the panel's far end
    assert checks.assignment_codes.tolist() == [[RejectionCode.OK, crossed], [crossed, RejectionCode.OK]]


def test_reach_is_measured_from_the_shoulder_to_the_flange(cell):
    shoulders = shoulder_positions(cell)
    T = grasp_pose(shoulders[0] + [0.5, 0.0, 0.0], [1, 0, 0], [0, 1, 0])  # pointing away from the left shoulder
    checks = grasp_checks(T[None], np.array([0.05]), cell, None)
    assert checks.reach[0, 0] == pytest.approx(0.5 - gripper.FLANGE_TO_BASE)
    edge = PlannerOptions(shoulder_reach=0.5 - gripper.FLANGE_TO_BASE - 1e-3)
    assert grasp_checks(T[None], np.array([0.05]), cell, None, edge).codes[0, 0] == RejectionCode.OUT_OF_REACH


def _grasps_near_the_box(n: int, seed: int, spread: float, min_width: float) -> tuple[np.ndarray, np.ndarray]:
    """(poses (n, 4, 4), widths (n,)): random orientations, positions within `spread` [m] of
    the box centre on each axis, widths from `min_width` to the full opening."""
    rng = np.random.default_rng(seed)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = Rotation.random(n, random_state=seed).as_matrix()
    poses[:, :3, 3] = BOX_CENTER + rng.uniform(-spread, spread, (n, 3))
    return poses, rng.uniform(min_width, gripper.MAX_OPENING, n)


def test_vectorised_geometry_matches_the_gripper_model_one_grasp_at_a_time(cell, box_points):
    poses, widths = _grasps_near_the_box(40, seed=3, spread=0.3, min_width=0.0)
    signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T
    for T, w, low in zip(poses, widths, lowest_corner_z(poses, widths)):
        corners = [
            T @ box.T_grasp_box @ np.r_[s * box.half_extents, 1.0] for box in gripper.collision_boxes(w) for s in signs
        ]
        assert low == pytest.approx(min(c[2] for c in corners), abs=1e-9)
    counts = points_between_fingers(poses, widths, box_points, margin=0.01)
    for T, w, count in zip(poses, widths, counts):
        region = gripper.closing_region(w)
        local = (box_points - (T @ region.T_grasp_box)[:3, 3]) @ (T @ region.T_grasp_box)[:3, :3]
        assert count == np.count_nonzero(np.all(np.abs(local) <= region.half_extents + 0.01, axis=1))
    batched = grasp_checks(poses, widths, cell, box_points)
    for k in (0, 7, 31):
        one = grasp_checks(poses[k : k + 1], widths[k : k + 1], cell, box_points)
        assert np.array_equal(one.codes[0], batched.codes[k])


def test_the_points_between_fingers_do_not_depend_on_how_the_grasps_are_chunked(box_points, monkeypatch):
    poses, widths = _grasps_near_the_box(25, seed=5, spread=0.1, min_width=0.02)
    whole = points_between_fingers(poses, widths, box_points, margin=0.0)
    assert whole.sum() > 0
    monkeypatch.setattr("planning.deployability.REGION_CHUNK_POINTS", 4 * len(box_points))  # chunks of 4 grasps
    assert np.array_equal(points_between_fingers(poses, widths, box_points, margin=0.0), whole)


def test_pairs_sharing_grasps_get_each_grasp_s_own_checks(cell, box_points):
    poses, widths = _grasps_near_the_box(12, seed=6, spread=0.3, min_width=0.02)
    rng = np.random.default_rng(6)
    i, j = rng.integers(0, 12, 60), rng.integers(0, 12, 60)  # 60 pairs of 12 grasps
    candidates = GraspCandidates(np.stack([poses[i], poses[j]], 1), np.stack([widths[i], widths[j]], 1),
                                 np.linspace(1.0, 0.1, 60), "test")  # fmt: skip
    pairs = deployable_pairs(candidates, cell, box_points)
    one_by_one = grasp_checks(candidates.poses.reshape(-1, 4, 4), candidates.widths.reshape(-1), cell, box_points)
    for field, expected in zip(pairs.grasps, one_by_one):
        assert np.array_equal(field, expected)
    assert len(np.unique(one_by_one.codes, axis=0)) > 1  # the grasps differ in their verdicts


def test_rules_can_be_chosen_and_selection_keeps_order_and_origin(cell, box_points):
    air, _ = HAND_MADE[RejectionCode.CLOSES_ON_AIR]
    far, _ = HAND_MADE[RejectionCode.OUT_OF_REACH]
    candidates = GraspCandidates.concatenate([GraspCandidates.from_pairs([GOOD]), air, far])  # origins 0, 0, 0
    candidates = GraspCandidates(candidates.poses, candidates.widths, candidates.quality, "test", np.array([5, 6, 7]))
    assert select_deployable(candidates, cell, box_points).origin.tolist() == [5]
    reach_only = select_deployable(candidates, cell, box_points, rules={RejectionCode.OUT_OF_REACH})
    assert reach_only.origin.tolist() == [5, 6]
    assert len(select_deployable(candidates, cell, None)) == 2  # no cloud: the finger rule is off
    assert len(select_deployable(GraspCandidates.empty(), cell, box_points)) == 0


def test_ik_reachable_is_the_search_s_ik_test_batched():
    """Over random grasps round the table, the batched unverified screen says exactly what the
    planner's own first IK test says (verified branches reaching grasp and pre-grasp on one
    branch, for the grasp or its half turn), arm by arm."""
    from planning import ik
    from planning.deployability import FLIP_Z, ik_reachable
    from robots import load_cell

    cell, options = load_cell(), PlannerOptions()
    rng = np.random.default_rng(4)
    poses = np.tile(np.eye(4), (120, 1, 1))
    poses[:, :3, :3] = Rotation.random(120, random_state=5).as_matrix()
    poses[:, :3, 3] = rng.uniform([-0.8, -0.6, 0.05], [0.8, 0.6, 0.6], size=(120, 3))
    batched = ik_reachable(poses, cell, options)
    expected = np.zeros_like(batched)
    for a, arm in enumerate(("left", "right")):
        T_base_world = np.linalg.inv(cell.config.arm(arm).T_world_base)
        for n, T in enumerate(poses):
            turns = np.stack([T, T @ FLIP_Z])
            pres = turns.copy()
            pres[:, :3, 3] -= options.pregrasp_offset * turns[:, :3, 2]
            valid = ik.solve_batch(T_base_world @ np.concatenate([turns, pres]) @ ik.T_GRASP_FLANGE).valid
            expected[n, a] = bool(np.any(valid[:2] & valid[2:]))
    assert 0.1 < expected.mean() < 0.9  # the set holds both kinds
    np.testing.assert_array_equal(batched, expected)
    assert ik_reachable(np.zeros((0, 4, 4)), cell).shape == (0, 2)


def test_the_palm_rule_finds_every_overlap_fcl_finds(box_points):
    # Random grasps around the box: wherever FCL puts the swept palm (grasp back to
    # pre-grasp) into one of the object's voxel boxes (the planner's collision world), the
    # vectorised rule says so too; it may also refuse a near miss, rarely.
    rng = np.random.default_rng(3)
    n = 300
    poses = np.stack(
        [grasp_pose(BOX_CENTER + rng.uniform(-1, 1, 3) * (BOX_HALF + 0.08), *_random_frame(rng)) for _ in range(n)]
    )
    widths = rng.uniform(0.02, gripper.MAX_OPENING, n)
    options = PlannerOptions()
    voxels = voxelize(box_points, options.voxel_size)
    rule = palm_meets_voxels(poses, widths, voxels, options.voxel_size, options.pregrasp_offset)
    truth = _palm_sweep_hits_fcl(poses, widths, voxels, options.voxel_size, options.pregrasp_offset)
    assert truth.sum() > 30 and (~truth).sum() > 30  # both kinds are in the sample
    assert np.all(rule[truth])
    assert np.mean(rule[~truth]) < 0.1


def _random_frame(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    R = Rotation.random(random_state=rng).as_matrix()
    return R[:, 2], R[:, 0]


def _palm_sweep_hits_fcl(poses, widths, voxels, voxel_size, sweep) -> np.ndarray:
    manager = fcl.DynamicAABBTreeCollisionManager()
    manager.registerObjects(
        [fcl.CollisionObject(fcl.Box(voxel_size, voxel_size, voxel_size), fcl.Transform(c)) for c in voxels]
    )
    manager.setup()
    hits = []
    for T, width in zip(poses, widths):
        palm = gripper.collision_boxes(float(width))[0]
        size = 2.0 * palm.half_extents + [0.0, 0.0, sweep]
        T_palm = T @ palm.T_grasp_box
        centre = T_palm[:3, 3] - T_palm[:3, 2] * sweep / 2.0
        data = fcl.CollisionData(request=fcl.CollisionRequest())
        manager.collide(fcl.CollisionObject(fcl.Box(*size), fcl.Transform(T_palm[:3, :3], centre)), data,
                        fcl.defaultCollisionCallback)  # fmt: skip
        hits.append(data.result.is_collision)
    return np.array(hits)
