"""Physics that matches the geometry: grasps sampled on a concave mesh's true surface start free."""

from __future__ import annotations

import numpy as np
import trimesh

from grasping.candidates import GraspCandidates
from grasping.grasp import BimanualGrasp, Grasp
from grasping.sampler import sample_antipodal
from sim_cell.grasp_trial import PENETRATION_OBJECT, TrialParams, TrialSimulator, trial_model_xml
from sim_cell.objects.mesh_import import mesh_object
from sim_cell.objects.sheet_thickening import _distance_scene, _distances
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
    """Trial outcomes of object-frame `pairs` on `obj` standing on the table."""
    T_world_object = np.eye(4)
    T_world_object[2, 3] = -obj.mesh.bounds[0, 2]  # its lowest point on the table top
    simulator = TrialSimulator(trial_model_xml(obj, T_world_object, "normal", SHORT), SHORT)
    candidates = GraspCandidates.from_pairs(pairs).transformed(T_world_object)
    return [simulator.run(poses, widths).reason for poses, widths in zip(candidates.poses, candidates.widths)]


def test_grasps_on_a_bowl_do_not_start_inside_it() -> None:
    obj = mesh_object(trimesh.util.concatenate(bowl()), 0.5)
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


def _inside_hull(hull: trimesh.Trimesh, points: np.ndarray, tolerance: float = 1e-6) -> np.ndarray:
    offsets = np.einsum("ij,ij->i", hull.face_normals, hull.triangles[:, 0])
    return np.all(points @ hull.face_normals.T - offsets <= tolerance, axis=1)


def test_cut_pieces_cover_the_solid_and_stand_proud_only_a_little() -> None:
    obj = mesh_object(trimesh.util.concatenate(bowl()), 0.5)
    assert len(obj.parts) > 1 and all(part.kind == "convex" for part in obj.parts)
    hulls = [part.to_mesh() for part in obj.parts]
    surface, _ = trimesh.sample.sample_surface(obj.mesh, 2000, seed=0)
    covered = np.any([_inside_hull(hull, surface) for hull in hulls], axis=0)
    assert covered.all()  # every surface point lies in (or on) some hull: nothing is missing
    proud = np.concatenate([trimesh.sample.sample_surface(hull, 20, seed=1)[0] for hull in hulls])
    proud = proud[~obj.mesh.contains(proud)]
    assert _distances(_distance_scene(obj.mesh), proud).max() < 0.008  # [m] hulls bridge concavities by mm only
