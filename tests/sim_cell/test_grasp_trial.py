"""Grasp trials on hand-made boxes resting on the table: lifts that must hold, and the ways a pair must fail."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
import trimesh

from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp, Grasp
from grasping.gripper_collision import ObjectCollisionModel
from robots import robotiq_2f140 as gripper
from sim_cell import grasp_trial
from sim_cell.disturbance import clear_of_grippers, cube_aim_points
from sim_cell.errors import TrialError
from sim_cell.grasp_trial import TrialParams, TrialRunner, run_trial, run_trials
from sim_cell.objects import make_object
from sim_cell.objects.primitive import rotation_to_quat
from sim_cell.placement import random_table_pose
from spatial import pose, yaw_rotation

ON_TABLE = np.eye(4)  # object frame origin at its bottom centre: resting on the table top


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
        T = np.asarray(T_world_object)
        p, q = T[:3, 3], rotation_to_quat(T[:3, :3])
        h = np.asarray(self.size) / 2
        joint = "<freejoint/>" if free else ""
        return (
            f'<body name="{name}" pos="{p[0]} {p[1]} {p[2]}" quat="{q[0]} {q[1]} {q[2]} {q[3]}">{joint}'
            f'<geom type="box" size="{h[0]} {h[1]} {h[2]}" pos="0 0 {h[2]}" density="{self.density}"/></body>'
        )


def grasp_at(centre: tuple[float, float, float], approach, closing, width: float) -> Grasp:
    """A grasp holding `centre` [m] between its pads, approaching along `approach`, closing along `closing`."""
    z = np.asarray(approach, dtype=np.float64) / np.linalg.norm(approach)
    x = np.asarray(closing, dtype=np.float64) / np.linalg.norm(closing)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, np.cross(z, x), z], axis=1)
    T[:3, 3] = np.asarray(centre) - gripper.GRASP_DEPTH * z
    return Grasp(T, width)


def top_grasp(x: float, box: BoxObject, depth: float = 0.03, y: float = 0.0) -> Grasp:
    """From above at `x` along the box, closing across its width, pads `depth` [m] below its top."""
    return grasp_at((x, y, box.size[2] - depth), (0, 0, -1), (0, 1, 0), box.size[1] + 0.02)


BEAM = BoxObject("beam", (0.6, 0.08, 0.12), 300.0)  # 1.7 kg
LONG_BEAM = BoxObject("long_beam", (1.2, 0.06, 0.1), 600.0)  # 4.3 kg
BOARD = BoxObject("board", (0.6, 0.3, 0.04), 300.0)  # lying flat on the table


def both_ends(box: BoxObject) -> BimanualGrasp:
    half = box.size[0] / 2 - 0.05
    return BimanualGrasp(top_grasp(-half, box), top_grasp(half, box), 1.0)


@pytest.mark.parametrize("condition", ["normal", "disturbance"])
def test_top_grasps_lift_a_beam_off_the_table(condition: str) -> None:
    result = run_trial(BEAM, ON_TABLE, both_ends(BEAM), condition)
    assert result.success, result
    assert result.reason == grasp_trial.OK
    assert result.object_lift == pytest.approx(TrialParams().lift_height, abs=0.02)
    assert result.sim_time == pytest.approx(TrialParams().duration, abs=1e-6)
    assert result.cube_hit is (True if condition == "disturbance" else None)


def test_the_same_pair_at_another_table_pose_gives_the_same_trial() -> None:
    T = pose(yaw_rotation(0.7), (0.1, -0.2, 0.0))
    moved = both_ends(BEAM).transformed(T)
    here, there = run_trial(BEAM, ON_TABLE, both_ends(BEAM)), run_trial(BEAM, T, moved)
    assert there.success and there.reason == here.reason
    assert there.object_lift == pytest.approx(here.object_lift, abs=2e-3)


def test_a_finger_through_the_table_fails_as_gripper_in_table() -> None:
    """Pinching a flat board's end closing vertically puts the lower finger in the table."""
    th = BOARD.size[2]
    end = grasp_at((-0.29, 0.0, th / 2), (1, 0, 0), (0, 0, 1), th + 0.02)
    other = grasp_at((0.29, 0.0, th / 2), (-1, 0, 0), (0, 0, 1), th + 0.02)
    result = run_trial(BOARD, ON_TABLE, BimanualGrasp(end, other, 1.0))
    assert not result.success and result.reason == grasp_trial.PENETRATION_TABLE
    assert result.sim_time == 0.0


def test_a_fingertip_just_inside_the_table_fails_but_one_just_above_it_does_not() -> None:
    """The table is rigid: 1.5 mm into it fails (an object would allow 2 mm); 1.5 mm above it is free."""

    def lowered_to(tip_z: float) -> BimanualGrasp:
        pair = both_ends(BEAM)
        first = pair.first.pose.copy()
        first[2, 3] += tip_z - (first[2, 3] + gripper.FINGER_LENGTH * first[2, 2])  # fingertips at tip_z
        widened = Grasp(first, pair.first.width)
        return BimanualGrasp(widened, pair.second, 1.0)

    inside = run_trial(BEAM, ON_TABLE, lowered_to(-0.0015))
    assert not inside.success and inside.reason == grasp_trial.PENETRATION_TABLE
    above = run_trial(BEAM, ON_TABLE, lowered_to(0.0015))
    assert above.reason != grasp_trial.PENETRATION_TABLE


def test_disturbance_cube_shakes_the_object_more() -> None:
    calm = run_trial(BEAM, ON_TABLE, both_ends(BEAM), "normal")
    shaken = run_trial(BEAM, ON_TABLE, both_ends(BEAM), "disturbance")
    assert shaken.rotation + shaken.slip > calm.rotation + calm.slip


def test_one_gripper_alone_fails() -> None:
    far_in_the_air = grasp_at((3.0, 0.0, 1.0), (0, 0, -1), (0, 1, 0), 0.08)
    result = run_trial(LONG_BEAM, ON_TABLE, BimanualGrasp(top_grasp(-0.5, LONG_BEAM), far_in_the_air, 1.0))
    assert not result.success and result.reason == grasp_trial.NO_CONTACT


def test_long_beam_held_at_one_end_stays_on_the_table() -> None:
    """Both grippers at one end: all pads touch, but the far end stays down (the table is no help)."""
    pair = BimanualGrasp(top_grasp(-0.55, LONG_BEAM), top_grasp(-0.42, LONG_BEAM), 1.0)
    result = run_trial(LONG_BEAM, ON_TABLE, pair)
    assert not result.success
    assert result.reason in (grasp_trial.SLIPPED, grasp_trial.LOST_CONTACT, grasp_trial.NOT_LIFTED)
    assert run_trial(LONG_BEAM, ON_TABLE, both_ends(LONG_BEAM)).success  # the same beam held at both ends


def test_grippers_closing_in_the_air_fail() -> None:
    pair = BimanualGrasp(top_grasp(-1.0, BEAM), top_grasp(1.0, BEAM), 1.0)
    result = run_trial(BEAM, ON_TABLE, pair)
    assert not result.success and result.reason == grasp_trial.NO_CONTACT


def test_gripper_starting_inside_the_object_fails() -> None:
    inside = top_grasp(-0.2, BEAM, depth=0.085)  # palm 1.5 cm deep in the beam, fingertips clear of the table
    result = run_trial(BEAM, ON_TABLE, BimanualGrasp(inside, both_ends(BEAM).second, 1.0))
    assert not result.success and result.reason == grasp_trial.PENETRATION_OBJECT
    assert result.sim_time == 0.0


def test_a_trial_names_the_geoms_that_start_inside_the_object() -> None:
    inside = top_grasp(-0.2, BEAM, depth=0.085)  # the palm 1.5 cm deep in the beam
    pair = GraspCandidates.from_pairs([BimanualGrasp(inside, both_ends(BEAM).second, 1.0)])
    simulator = grasp_trial.TrialSimulator(grasp_trial.trial_model_xml(BEAM, ON_TABLE, "normal"), TrialParams())
    hits = simulator.start_penetrations(pair.poses[0], pair.widths[0])
    assert [(h.gripper, h.geom) for h in hits] == [(0, "housing")]
    assert 0.01 < hits[0].depth < 0.02  # 15 mm, as placed
    palm = gripper.body_box()
    np.testing.assert_allclose(hits[0].half_extents, palm.half_extents)
    np.testing.assert_allclose(
        hits[0].T_world_box[:3, 3], inside.pose[:3, :3] @ palm.T_grasp_box[:3, 3] + inside.pose[:3, 3]
    )
    clear = GraspCandidates.from_pairs([both_ends(BEAM)])
    assert simulator.start_penetrations(clear.poses[0], clear.widths[0]) == []
    assert simulator.run(pair.poses[0], pair.widths[0]).reason == grasp_trial.PENETRATION_OBJECT


def test_grippers_inside_each_other_fail() -> None:
    grasp = both_ends(BEAM).first
    T = grasp.pose.copy()
    T[0, 3] += 0.01
    result = run_trial(BEAM, ON_TABLE, BimanualGrasp(grasp, Grasp(T, grasp.width), 1.0))
    assert not result.success and result.reason == grasp_trial.PENETRATION_GRIPPERS


def test_parallel_trials_equal_sequential_ones() -> None:
    pairs = GraspCandidates.from_pairs([
        both_ends(LONG_BEAM),
        BimanualGrasp(top_grasp(-1.0, LONG_BEAM), top_grasp(1.0, LONG_BEAM), 1.0),
        BimanualGrasp(top_grasp(-0.55, LONG_BEAM), top_grasp(-0.42, LONG_BEAM), 1.0),
    ])  # fmt: skip
    sequential = run_trials(LONG_BEAM, ON_TABLE, pairs, "normal", TrialParams(), workers=1)
    parallel = run_trials(LONG_BEAM, ON_TABLE, pairs, "normal", TrialParams(), workers=2)
    assert [r.success for r in sequential] == [True, False, False]
    assert parallel == sequential


def test_bad_parameters_and_conditions_raise() -> None:
    with pytest.raises(TrialError, match="grip_force"):
        TrialParams(grip_force=200.0)
    with pytest.raises(TrialError, match="timestep"):
        TrialParams(timestep=0.0)
    with pytest.raises(TrialError, match="Allowed conditions"):
        run_trial(BEAM, ON_TABLE, both_ends(BEAM), "windy")  # type: ignore[arg-type]
    with pytest.raises(TrialError, match="one pair"):
        run_trial(BEAM, ON_TABLE, GraspCandidates.from_pairs([both_ends(BEAM)] * 2))
    with pytest.raises(TrialError, match="T_world_object"):
        TrialRunner(1).run(BEAM, np.eye(3), [both_ends(BEAM)])


def test_a_procedural_tote_is_lifted_by_its_end_walls() -> None:
    """A SimObject (primitive geoms, explicit inertia) at a table pose, pinched at both end rims."""
    tote = make_object("tote", 0)
    model = ObjectCollisionModel(tote.mesh)
    top = tote.mesh.bounds[1, 2]
    z = top - 0.008
    grasps = []
    for side in (-1, 1):  # the end wall's inner face and the ledge's outer face
        t_in, _ = model.cast_rays(np.array([[0.0, 0.0, z]]), np.array([[side, 0.0, 0.0]]))
        far = np.array([[side * (tote.mesh.bounds[1, 0] + 0.1), 0.0, z]])
        t_out, _ = model.cast_rays(far, np.array([[-side, 0.0, 0.0]]))
        x_in, x_out = side * t_in[0], far[0, 0] - side * t_out[0]
        grasps.append(grasp_at(((x_in + x_out) / 2, 0.0, z), (0, 0, -1), (side, 0, 0), abs(x_out - x_in) + 0.02))
    T = pose(yaw_rotation(0.4), (0.05, -0.03, 0.0))
    pair = BimanualGrasp(*grasps, 1.0).transformed(T)
    result = run_trial(tote, T, pair, "disturbance")
    assert result.success, result
    assert result.cube_hit is True


@pytest.mark.parametrize("family", __import__("sim_cell.objects", fromlist=["FAMILIES"]).FAMILIES)
def test_the_cube_hits_an_object_of_every_family(family: str) -> None:
    obj = make_object(family, 1_000_003)
    T = random_table_pose(obj, np.random.default_rng(3))
    assert grasp_trial.cube_hits_object(obj, T, TrialParams(timestep=0.004))


def test_a_pool_reports_its_workers_cpu_time() -> None:
    with TrialRunner(2) as runner:
        runner.run(BEAM, ON_TABLE, [both_ends(BEAM)] * 2)
        assert runner.worker_cpu_seconds > 0.0
    with TrialRunner(1) as alone:
        alone.run(BEAM, ON_TABLE, [both_ends(BEAM)])
        assert alone.worker_cpu_seconds == 0.0  # it ran in this process


def test_the_cube_falls_past_grippers_that_stand_over_the_middle() -> None:
    """A pair holding the beam near its middle shields the preferred aim: the cube goes elsewhere, and hits."""
    aims = cube_aim_points(BEAM.mesh, TrialParams().disturbance_size)
    middle = BimanualGrasp(top_grasp(-0.06, BEAM), top_grasp(0.06, BEAM), 1.0)
    poses, widths = GraspCandidates.from_pairs([middle]).poses[0], np.full(2, BEAM.size[1] + 0.02)
    assert abs(aims[0, 0]) < 0.05 and not clear_of_grippers(aims[:1], poses, widths, 0.1)[0]
    result = run_trial(BEAM, ON_TABLE, middle, "disturbance")
    assert result.cube_hit is True


def test_wide_open_fingers_close_all_the_way_onto_a_thin_plate() -> None:
    """Opened 120 mm on a 10 mm plate, each finger travels 55 mm: more than `close_time` at
    `closing_speed` allows (30 mm), so they close on until they touch."""
    plate = BoxObject("plate", (0.5, 0.01, 0.15), 600.0)  # standing on its long edge
    half = plate.size[0] / 2 - 0.06
    wide = [grasp_at((x, 0.0, plate.size[2] - 0.03), (0, 0, -1), (0, 1, 0), 0.12) for x in (-half, half)]
    params = TrialParams()
    assert params.closing_time([0.12, 0.12]) > params.close_time
    result = run_trial(plate, ON_TABLE, BimanualGrasp(*wide, 1.0))
    assert result.success, result
    longer = params.closing_time([0.12, 0.12]) - params.close_time
    assert params.duration < result.sim_time <= params.duration + longer + 1e-6
