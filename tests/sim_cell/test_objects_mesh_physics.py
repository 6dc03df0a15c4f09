"""Physics that matches the geometry: grasps sampled on a concave mesh's true surface start free."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from grasping.grasp import BimanualGrasp, Grasp
from grasping.sampler import sample_antipodal
from sim_cell.grasp_trial import PENETRATION_OBJECT, TrialParams, TrialSimulator, pair_arrays, trial_model_xml
from sim_cell.objects.mesh_import import mesh_object
from sim_cell.objects.user_meshes import bowl, pail_with_handle

# Only the start of a trial matters here (the gripper_in_object check); keep the rest short.
SHORT = TrialParams(timestep=0.004, close_time=0.1, settle_time=0.0, lift_height=0.01, lift_speed=0.1, hold_time=0.05)


def _pairs(found, index: np.ndarray, n: int) -> list[BimanualGrasp]:
    """Pairs of the grasps at `index`, each with the one farthest from it (no gripper overlap)."""
    grasps = [Grasp(found.grasps.poses[i], float(found.grasps.widths[i])) for i in index]
    positions = np.array([g.pose[:3, 3] for g in grasps])
    pairs = []
    for a in range(min(n, len(grasps))):
        b = int(np.argmax(np.linalg.norm(positions - positions[a], axis=1)))
        pairs.append(BimanualGrasp(grasps[a], grasps[b], 1.0))
    return pairs


def _reasons(obj, pairs: list[BimanualGrasp]) -> list[str]:
    simulator = TrialSimulator(trial_model_xml(obj, "normal", SHORT), SHORT)
    return [simulator.run(*pair_arrays(pair)).reason for pair in pairs]


def test_grasps_on_a_bowl_do_not_start_inside_it() -> None:
    obj = mesh_object(trimesh.util.concatenate(bowl()), 0.5)
    assert [part.kind for part in obj.parts] == ["sdf"]
    found = sample_antipodal(obj.mesh, 32, np.random.default_rng(0))
    assert len(found) >= 8
    # Grasps that pinch the wall: one pad on the inner, concave side of the bowl.
    reasons = _reasons(obj, _pairs(found, np.arange(len(found)), 6))
    assert PENETRATION_OBJECT not in reasons, reasons


def test_grasps_on_a_concave_handle_do_not_start_inside_it() -> None:
    obj = mesh_object(trimesh.util.concatenate(pail_with_handle()), 0.45)
    found = sample_antipodal(obj.mesh, 256, np.random.default_rng(1))
    r_top = obj.mesh.bounds[1, 1]  # the pail's rim radius: the handle sticks out beyond it along +x
    on_handle = np.flatnonzero(found.contacts[:, :, 0].min(axis=1) > r_top + 0.01)
    assert len(on_handle) >= 3
    reasons = _reasons(obj, _pairs(found, on_handle, 3))
    assert PENETRATION_OBJECT not in reasons, reasons


@pytest.mark.parametrize("build", [bowl, pail_with_handle])
def test_sdf_pieces_cover_the_solid_exactly(build) -> None:
    obj = mesh_object(trimesh.util.concatenate(build()), 0.5)
    pieces = [part.to_mesh() for part in obj.parts]
    points, _ = trimesh.sample.sample_surface(obj.mesh, 500, seed=0)
    distance = np.min([np.abs(trimesh.proximity.signed_distance(p, points)) for p in pieces], axis=0)
    assert distance.max() < 1e-6  # every surface point of the object lies on a piece's surface
