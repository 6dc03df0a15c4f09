"""Where the routine's ranked pairs come from: the network, or an analytic source.

A grasp source is a callable `(points (N, 3) world [m]) -> list[BimanualGrasp]`, best
first (`cell.pick_lift.GraspSource`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cell.errors import RoutineError
from grasping.grasp import BimanualGrasp
from robots import robotiq_2f140 as gripper
from robots import ur5e

GRASP_SOURCES: tuple[str, ...] = ("model", "analytic")


@dataclass
class ModelGraspSource:
    """BiGraspFormer (`grasping.load_model`) on the registered cloud.

    checkpoint: a checkpoint file (None: the shipped one). top_k: pairs kept.
    views: yaw turns of the cloud whose pairs are pooled (`grasping.GraspPredictor`): the
        reach filter drops most of one view's pairs for a big object, so the planner gets
        more reachable candidates from several.
    """

    checkpoint: str | Path | None = None
    top_k: int | None = None  # the planner walks down the ranking itself
    device: str = "cpu"
    views: int = 4
    refine: bool = True  # snap the predicted grasps onto the cloud (grasping.refinement)
    max_refined_pairs: int | None = 48
    max_refine_tries: int = 256  # pairs tried at most: a cloud nothing snaps onto fails in seconds
    shoulders: np.ndarray | None = None  # (2, 3) [m]; pairs beyond reach are dropped before refining
    reach: float = 0.95  # [m] shoulder to tool flange (planning.PlannerOptions.shoulder_reach)

    def __post_init__(self) -> None:
        import grasping

        self.predictor = grasping.load_model(self.checkpoint, self.device, views=self.views)

    def __call__(self, points: np.ndarray) -> list[BimanualGrasp]:
        pairs = self.predictor.predict(points, top_k=self.top_k)
        if self.shoulders is not None:
            pairs = [p for p in pairs if self._reachable(p)]
        if not self.refine:
            return pairs
        from grasping.refinement import refine_pairs

        refined = refine_pairs(
            pairs[: self.max_refine_tries],
            points,
            max_pairs=None if self.max_refined_pairs is None else 2 * self.max_refined_pairs,
        )
        if self.shoulders is not None:  # the snap may have moved a grasp out of reach
            refined = [p for p in refined if self._reachable(p)]
        return refined[: self.max_refined_pairs]

    def _reachable(self, pair: BimanualGrasp) -> bool:
        """Whether one arm can reach each grasp, the two arms taking different grasps."""
        # The planner's reach test is on the tool flange, FLANGE_TO_BASE behind the grasp.
        positions = np.stack([g.position - gripper.FLANGE_TO_BASE * g.approach for g in (pair.first, pair.second)])
        d = np.linalg.norm(positions[:, None] - np.asarray(self.shoulders)[None], axis=-1)  # (grasp, arm)
        ok = d <= self.reach
        return bool((ok[0, 0] and ok[1, 1]) or (ok[0, 1] and ok[1, 0]))


@dataclass
class AnalyticGraspSource:
    """Antipodal grasps sampled on a known mesh, paired by the analytic DA2 quality.

    For the simulated cell (the mesh and centre of mass are the simulator's truth) and
    for tests: the routine can run end to end without a trained network.

    Before pairing, single grasps the cell cannot use are dropped (`deployable`): ones
    that approach from below the horizontal, whose gripper would dip into the table, or
    that lie beyond both shoulders' reach.

    mesh_world: trimesh in the world frame; com_world (3,) [m].
    shoulders: (2, 3) [m] shoulder positions of the arms (None: no reach filter).
    """

    mesh_world: Any
    com_world: np.ndarray
    n_grasps: int = 256
    n_pairs: int = 512
    seed: int = 0
    shoulders: np.ndarray | None = None
    reach: float = 0.9  # [m] shoulder to grasp origin
    max_approach_z: float = 0.2  # approach z component; > 0 means from below
    table_clearance: float = 0.005  # [m] lowest gripper box corner above the table top

    def deployable(self, poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """(N,) mask of grasps (N, 4, 4), (N,) the cell can execute (see class doc)."""
        keep = poses[:, 2, 2] <= self.max_approach_z
        lowest = np.full(len(poses), np.inf)
        signs = np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).reshape(3, -1).T  # (8, 3)
        for i, (T, w) in enumerate(zip(poses, widths)):
            for box in gripper.collision_boxes(float(w)):
                corners = (signs * box.half_extents) @ box.T_grasp_box[:3, :3].T + box.T_grasp_box[:3, 3]
                lowest[i] = min(lowest[i], float(np.min(corners @ T[2, :3] + T[2, 3])))
        keep &= lowest >= self.table_clearance
        if self.shoulders is not None:
            d = np.linalg.norm(poses[:, None, :3, 3] - np.asarray(self.shoulders)[None], axis=-1)  # (N, 2)
            keep &= d.min(axis=1) <= self.reach
        return keep

    def __call__(self, points: np.ndarray) -> list[BimanualGrasp]:
        from grasping.baselines import analytic_pairs
        from grasping.sampler import sample_antipodal

        rng = np.random.default_rng(self.seed)
        sampled = sample_antipodal(self.mesh_world, self.n_grasps, rng)
        if len(sampled) < 2:
            return []
        keep = np.flatnonzero(self.deployable(sampled.grasps.poses, sampled.grasps.widths))
        if keep.size < 2:
            return []
        sampled = sampled.select(keep)
        return analytic_pairs(sampled.grasps, np.asarray(self.com_world, float), sampled.contacts, sampled.normals, self.n_pairs)


def shoulder_positions(cell_config: Any) -> np.ndarray:
    """(2, 3) [m] the arms' shoulder joints (base + the first DH offset), left then right."""
    return np.array([(arm.T_world_base @ np.array([0.0, 0.0, ur5e.DH_D[0], 1.0]))[:3] for arm in cell_config.arms])


def analytic_source_for(obj: Any, T_world_object: np.ndarray, cell_config: Any = None, seed: int = 0) -> AnalyticGraspSource:
    """The analytic source for a `SimObject` at `T_world_object` in the cell `cell_config`."""
    T = np.asarray(T_world_object, float)
    shoulders = None if cell_config is None else shoulder_positions(cell_config)
    return AnalyticGraspSource(obj.mesh_in_world(T), T[:3, :3] @ obj.com + T[:3, 3], seed=seed, shoulders=shoulders)


def model_checkpoint_available(checkpoint: str | Path | None = None) -> bool:
    """Whether the checkpoint (default: the shipped one) exists."""
    if checkpoint is not None:
        return Path(checkpoint).is_file()
    try:
        from grasping.predictor import default_checkpoint_path
    except ImportError:
        return False
    return default_checkpoint_path().is_file()


def check_source_name(name: str) -> str:
    if name not in GRASP_SOURCES + ("auto",):
        raise RoutineError(f"grasp source {name!r} does not exist. Available: {list(GRASP_SOURCES + ('auto',))}")
    return name
