"""Where the routine's ranked pairs come from: the network, or an analytic source.

A grasp source is a callable `(points (N, 3) world [m]) -> GraspCandidates`, best first
(`cell.pick_lift.GraspSource`). Given the cell, every source drops what the cell cannot
execute with the planner's own filter (`planning.deployability`, constants in
`PlannerOptions`), so the source and the planner agree on it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Collection

import numpy as np

import grasping
from cell.errors import RoutineError
from grasping.candidates import GraspCandidates
from grasping.refinement import refine_pairs
from planning.deployability import GRASP_RULES, PAIR_RULES, grasp_checks, select_deployable
from planning.planner_options import PlannerOptions
from planning.rejection import RejectionCode
from robots.cell_config import CellConfig

if TYPE_CHECKING:  # a type only: the predictor module imports torch
    from grasping.predictor import ArmFilter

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
    cell: CellConfig | None = None  # None: no deployability filter; else pairs beyond reach go before refining
    planner_options: PlannerOptions = PlannerOptions()  # the filter's constants

    def __post_init__(self) -> None:
        self.predictor = grasping.load_model(self.checkpoint, self.device, views=self.views)

    def __call__(self, points: np.ndarray) -> GraspCandidates:
        candidates = self.predictor.predict_candidates(points, self.top_k, self._arm_filter(points))
        if self.cell is not None:  # the snap moves a grasp a few cm at most: reach first, the rest after
            candidates = self._deployable(candidates, points, self._single_rules())
        if not self.refine:
            return self._deployable(candidates, points)
        refined = refine_pairs(  # takes and gives BimanualGrasp lists (it does not keep `origin`)
            candidates.top(self.max_refine_tries).to_pairs(),
            points,
            max_pairs=None if self.max_refined_pairs is None else 2 * self.max_refined_pairs,
        )
        candidates = GraspCandidates.from_pairs(refined, "bigraspformer_refined")
        return self._deployable(candidates, points).top(self.max_refined_pairs)

    def _single_rules(self) -> tuple[RejectionCode, ...]:
        """The rules the raw proposals must pass: all of them, or with refinement only the
        one a snap of a few centimetres cannot change (reach)."""
        return (RejectionCode.OUT_OF_REACH,) if self.refine else GRASP_RULES

    def _arm_filter(self, points: np.ndarray) -> ArmFilter | None:
        """Which arm can take each single proposal (`grasping.predictor.ArmFilter`), by the planner's rules."""
        if self.cell is None:
            return None
        cell, options, rules = self.cell, self.planner_options, self._single_rules()
        return lambda poses, widths: grasp_checks(poses, widths, cell, points, options, rules).ok

    def _deployable(self, candidates: GraspCandidates, points: np.ndarray,
                    rules: Collection[RejectionCode] = PAIR_RULES) -> GraspCandidates:  # fmt: skip
        """The rows the cell can execute (`planning.deployability`); all of them without a cell."""
        if self.cell is None:
            return candidates
        return select_deployable(candidates, self.cell, points, self.planner_options, rules)


@dataclass
class AnalyticGraspSource:
    """Antipodal grasps sampled on a known mesh, paired by the analytic DA2 quality.

    For the simulated cell (the mesh and centre of mass are the simulator's truth) and
    for tests: the routine can run end to end without a trained network.

    Before pairing, single grasps the cell cannot use are dropped (`deployable`): ones
    that approach from below, whose gripper would dip into the table, or that neither
    arm reaches; after pairing, the pairs the planner's filter turns down
    (`planning.deployability`, constants in `planner_options`).

    mesh_world: trimesh in the world frame; com_world (3,) [m].
    cell: the cell's layout (None: no deployability filter).
    """

    mesh_world: Any
    com_world: np.ndarray
    n_grasps: int = 256
    n_pairs: int = 512
    seed: int = 0
    cell: CellConfig | None = None
    planner_options: PlannerOptions = PlannerOptions()

    def deployable(self, poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
        """(N,) mask of grasps (N, 4, 4), (N,) some arm can execute (the per-grasp rules but the cloud's)."""
        if self.cell is None:
            return np.ones(len(poses), dtype=bool)
        rules = (RejectionCode.APPROACH_FROM_BELOW, RejectionCode.BELOW_TABLE, RejectionCode.OUT_OF_REACH)
        return grasp_checks(poses, widths, self.cell, None, self.planner_options, rules).ok.any(axis=1)

    def __call__(self, points: np.ndarray) -> GraspCandidates:
        from grasping.baselines import analytic_pairs
        from grasping.sampler import sample_antipodal

        rng = np.random.default_rng(self.seed)
        sampled = sample_antipodal(self.mesh_world, self.n_grasps, rng)
        if len(sampled) < 2:
            return GraspCandidates.empty("analytic")
        keep = np.flatnonzero(self.deployable(sampled.grasps.poses, sampled.grasps.widths))
        if keep.size < 2:
            return GraspCandidates.empty("analytic")
        sampled = sampled.select(keep)
        pairs = analytic_pairs(sampled.grasps, np.asarray(self.com_world, float), sampled.contacts, sampled.normals, self.n_pairs)
        candidates = GraspCandidates.from_pairs(pairs, "analytic")
        if self.cell is None or len(candidates) == 0:
            return candidates
        return select_deployable(candidates, self.cell, points, self.planner_options)


def analytic_source_for(
    obj: Any,
    T_world_object: np.ndarray,
    cell_config: CellConfig | None = None,
    seed: int = 0,
    planner_options: PlannerOptions = PlannerOptions(),
) -> AnalyticGraspSource:
    """The analytic source for a `SimObject` at `T_world_object` in the cell `cell_config`."""
    T = np.asarray(T_world_object, float)
    return AnalyticGraspSource(obj.mesh_in_world(T), T[:3, :3] @ obj.com + T[:3, 3], seed=seed, cell=cell_config,
                               planner_options=planner_options)  # fmt: skip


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
