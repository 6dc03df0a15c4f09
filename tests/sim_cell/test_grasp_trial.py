"""Grasp trials on hand-made boxes: lifts that must hold, and the ways a pair must fail."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import trimesh

from grasping.grasp import BimanualGrasp, Grasp
from sim_cell import grasp_trial
from sim_cell.errors import TrialError
from sim_cell.grasp_trial import TrialParams, run_trial, run_trials


@dataclass(frozen=True)
class BoxObject:
    """A solid box standing on its bottom face (object frame origin at the bottom centre)."""

    name: str
    size: tuple[float, float, float]
    density: float  # [kg/m^3]

    @property
    def mesh(self) -> trimesh.Trimesh:
        mesh = trimesh.creation.box(self.size)
        mesh.apply_translation([0.0, 0.0, self.size[2] / 2])
        return mesh

    def mjcf_body(self, name: str, T_world_object: np.ndarray, free: bool = True) -> str:
        p = np.asarray(T_world_object)[:3, 3]
        h = np.asarray(self.size) / 2
        joint = "<freejoint/>" if free else ""
        return (
            f'<body name="{name}" pos="{p[0]} {p[1]} {p[2]}">{joint}'
            f'<geom type="box" size="{h[0]} {h[1]} {h[2]}" pos="0 0 {h[2]}" density="{self.density}"/></body>'
        )


def end_grasp(x: float, y: float, z: float, inward: float, width: float, standoff: float = 0.01) -> Grasp:
    """A grasp on a board end at x, approaching along +x * inward, closing along z."""
    approach = np.array([inward, 0.0, 0.0])
    closing = np.array([0.0, 0.0, 1.0])
    T = np.eye(4)
    T[:3, :3] = np.stack([closing, np.cross(approach, closing), approach], axis=1)
    T[:3, 3] = (x - inward * standoff, y, z)
    return Grasp(T, width)


BOARD = BoxObject("board", (0.6, 0.3, 0.08), 300.0)  # 4.3 kg
LONG_BOARD = BoxObject("long_board", (1.2, 0.3, 0.03), 600.0)  # 6.5 kg


def both_ends(box: BoxObject) -> BimanualGrasp:
    half, th = box.size[0] / 2, box.size[2]
    return BimanualGrasp(end_grasp(-half, 0, th / 2, 1, th), end_grasp(half, 0, th / 2, -1, th), 1.0)


@pytest.mark.parametrize("condition", ["normal", "disturbance"])
def test_opposed_pair_lifts_a_board(condition: str) -> None:
    result = run_trial(BOARD, both_ends(BOARD), condition)
    assert result.success, result
    assert result.reason == grasp_trial.OK
    assert result.object_lift == pytest.approx(TrialParams().lift_height, abs=0.02)
    assert result.sim_time == pytest.approx(TrialParams().duration, abs=1e-6)


def test_disturbance_cube_shakes_the_object_more() -> None:
    calm = run_trial(BOARD, both_ends(BOARD), "normal")
    shaken = run_trial(BOARD, both_ends(BOARD), "disturbance")
    assert shaken.rotation + shaken.slip > calm.rotation + calm.slip


def test_one_gripper_alone_fails_on_a_long_board() -> None:
    th = LONG_BOARD.size[2]
    near = end_grasp(-0.6, 0, th / 2, 1, th)
    far_in_the_air = end_grasp(3.0, 0, 1.0, -1, th)
    result = run_trial(LONG_BOARD, BimanualGrasp(near, far_in_the_air, 1.0))
    assert not result.success
    assert result.reason == grasp_trial.NO_CONTACT


def test_long_board_held_at_one_end_tips_out() -> None:
    """Both grippers on the same end: all pads touch, but the board rotates out."""
    th = LONG_BOARD.size[2]
    pair = BimanualGrasp(end_grasp(-0.6, -0.08, th / 2, 1, th), end_grasp(-0.6, 0.08, th / 2, 1, th), 1.0)
    result = run_trial(LONG_BOARD, pair)
    assert not result.success
    assert result.reason in (grasp_trial.SLIPPED, grasp_trial.LOST_CONTACT)
    assert result.rotation > 0.1 or result.slip > TrialParams().max_slip
    assert run_trial(LONG_BOARD, both_ends(LONG_BOARD)).success  # the same board held at both ends


def test_grippers_closing_in_the_air_fail() -> None:
    th = LONG_BOARD.size[2]
    pair = BimanualGrasp(end_grasp(-2.0, 0, th / 2, 1, th), end_grasp(2.0, 0, th / 2, -1, th), 1.0)
    result = run_trial(LONG_BOARD, pair)
    assert not result.success and result.reason == grasp_trial.NO_CONTACT


def test_gripper_starting_inside_the_object_fails() -> None:
    th = BOARD.size[2]
    inside = end_grasp(-0.1, 0, th / 2, 1, th, standoff=-0.1)  # palm buried 10 cm deep
    result = run_trial(BOARD, BimanualGrasp(inside, both_ends(BOARD).second, 1.0))
    assert not result.success and result.reason == grasp_trial.PENETRATION_OBJECT
    assert result.sim_time == 0.0


def test_grippers_inside_each_other_fail() -> None:
    grasp = both_ends(BOARD).first
    T = grasp.pose.copy()
    T[1, 3] += 0.01
    result = run_trial(BOARD, BimanualGrasp(grasp, Grasp(T, grasp.width), 1.0))
    assert not result.success and result.reason == grasp_trial.PENETRATION_GRIPPERS


def test_parallel_trials_equal_sequential_ones() -> None:
    th = LONG_BOARD.size[2]
    pairs = [
        both_ends(LONG_BOARD),
        BimanualGrasp(end_grasp(-2.0, 0, th / 2, 1, th), end_grasp(2.0, 0, th / 2, -1, th), 1.0),
        BimanualGrasp(end_grasp(-0.6, -0.08, th / 2, 1, th), end_grasp(-0.6, 0.08, th / 2, 1, th), 1.0),
    ]
    sequential = run_trials(LONG_BOARD, pairs, "normal", TrialParams(), workers=1)
    parallel = run_trials(LONG_BOARD, pairs, "normal", TrialParams(), workers=2)
    assert [r.success for r in sequential] == [True, False, False]
    assert parallel == sequential


def test_bad_parameters_and_conditions_raise() -> None:
    with pytest.raises(TrialError, match="grip_force"):
        TrialParams(grip_force=200.0)
    with pytest.raises(TrialError, match="timestep"):
        TrialParams(timestep=0.0)
    with pytest.raises(TrialError, match="Allowed conditions"):
        run_trial(BOARD, both_ends(BOARD), "windy")  # type: ignore[arg-type]


def test_a_procedural_object_is_lifted_by_its_ends() -> None:
    """H2's SimObject (primitive geoms, explicit inertia) in the same trial."""
    from sim_cell.objects import make_object

    board = make_object("long_board", 0)
    (x0, _, z0), (x1, _, z1) = board.mesh.bounds
    th = z1 - z0
    pair = BimanualGrasp(end_grasp(x0, 0, th / 2, 1, th + 0.01), end_grasp(x1, 0, th / 2, -1, th + 0.01), 1.0)
    result = run_trial(board, pair, "disturbance")
    assert result.success, result
