import numpy as np
import pytest
import trimesh

from grasping.errors import InvalidCloudError
from grasping.grasp import BimanualGrasp, Grasp
from grasping.refinement import RefinementParams, refine_grasp, refine_pairs
from robots import robotiq_2f140 as gripper

BOARD_THICKNESS = 0.05  # [m] along world x
BOARD_TOP = 0.40  # [m]


def board_cloud(spacing: float = 0.012) -> np.ndarray:
    """Surface points of an upright board 5 cm thick (x), 0.6 m long (y), 0.4 m high."""
    board = trimesh.creation.box(extents=(BOARD_THICKNESS, 0.6, BOARD_TOP))
    board.apply_translation((0.0, 0.0, BOARD_TOP / 2))
    points, _ = trimesh.sample.sample_surface_even(board, int(board.area / spacing**2), seed=0)
    return np.asarray(points)


def top_down_grasp(x: float, y: float, z_origin: float, width: float = 0.10) -> Grasp:
    """A grasp approaching straight down (z = -world z), closing along world x."""
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (x, y, z_origin)
    return Grasp(pose, width)


def test_seed_off_the_board_snaps_onto_its_top_edge():
    points = board_cloud()
    # 3 cm to the side and 3 cm too deep: the left finger would be inside the board.
    seed = top_down_grasp(0.03, 0.1, BOARD_TOP + gripper.FINGER_LENGTH - 0.08)
    refined = refine_grasp(seed, points)
    assert refined is not None
    params = RefinementParams()
    assert abs(refined.position[0]) < 0.005  # centred on the board
    assert refined.width == pytest.approx(BOARD_THICKNESS + 2 * params.width_clearance, abs=0.006)
    # the palm is clear of the top edge, the pads reach over it
    assert refined.position[2] - BOARD_TOP == pytest.approx(params.palm_clearance, abs=0.006)
    assert np.allclose(refined.approach, seed.approach)


def test_grasp_in_empty_air_is_dropped():
    assert refine_grasp(top_down_grasp(0.5, 0.0, 0.9), board_cloud()) is None


def test_object_wider_than_the_stroke_is_dropped():
    block = trimesh.creation.box(extents=(0.30, 0.30, 0.30))
    block.apply_translation((0, 0, 0.15))
    points = np.asarray(trimesh.sample.sample_surface_even(block, 3000, seed=0)[0])
    assert refine_grasp(top_down_grasp(0.0, 0.0, 0.38), points) is None


def test_refined_gripper_does_not_reach_into_the_table():
    points = board_cloud()
    seed = top_down_grasp(0.0, 0.1, BOARD_TOP + 0.02)
    no_table = RefinementParams(table_z=None)
    assert refine_grasp(seed, points, no_table) is not None
    high_table = RefinementParams(table_z=BOARD_TOP - 0.03)  # fingertips would dip below it
    assert refine_grasp(seed, points, high_table) is None


def test_pairs_keep_their_rank_and_drop_when_either_grasp_fails():
    points = board_cloud()
    good_a = top_down_grasp(0.02, 0.2, BOARD_TOP + 0.03)
    good_b = top_down_grasp(-0.02, -0.2, BOARD_TOP + 0.03)
    in_air = top_down_grasp(0.6, 0.0, 1.0)
    pairs = [
        BimanualGrasp(good_a, in_air, 0.9),
        BimanualGrasp(good_a, good_b, 0.8),
        BimanualGrasp(good_b, good_a, 0.7),
    ]
    refined = refine_pairs(pairs, points)
    assert [p.quality for p in refined] == [0.8, 0.7]
    assert refine_pairs(pairs, points, max_pairs=1)[0].quality == 0.8


def test_pair_collapsing_onto_one_spot_is_dropped():
    points = board_cloud()
    a = top_down_grasp(0.02, 0.0, BOARD_TOP + 0.03)
    b = top_down_grasp(-0.02, 0.01, BOARD_TOP + 0.03)
    assert refine_pairs([BimanualGrasp(a, b, 0.5)], points) == []


@pytest.mark.parametrize("cloud", [np.zeros((0, 3)), np.full((10, 3), np.nan), np.zeros((5, 2))])
def test_bad_cloud_is_refused(cloud):
    with pytest.raises(InvalidCloudError):
        refine_pairs([], cloud)


def test_low_rim_is_held_higher_on_the_pads_clear_of_the_table():
    # a 6 cm wall: reaching down to the usual depth would put the fingertips 5 mm into the table
    rim_height = 0.06
    wall = trimesh.creation.box(extents=(0.02, 0.5, rim_height))
    wall.apply_translation((0.0, 0.0, rim_height / 2))
    points = np.asarray(trimesh.sample.sample_surface_even(wall, 4000, seed=0)[0])
    params = RefinementParams()
    refined = refine_grasp(top_down_grasp(0.0, 0.0, rim_height + 0.02), points, params)
    assert refined is not None
    tips_z = refined.position[2] - gripper.FINGER_LENGTH
    assert tips_z >= params.table_z + params.table_clearance - 1e-6
    # still deep enough: the pads reach at least 30 mm down the wall
    assert rim_height - tips_z >= 0.03
    assert (
        refine_grasp(top_down_grasp(0.0, 0.0, rim_height + 0.02), points, RefinementParams(max_table_backoff=0.0))
        is None
    )
