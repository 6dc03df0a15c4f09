"""Where the routine's ranked pairs come from: the network, the cloud-only analytic source, or
(in simulation only) the oracle.

A grasp source is a callable `(points (N, 3) world [m]) -> GraspCandidates`, best first
(`cell.pick_lift.GraspSource`); one with `uses_normals` also takes the registered cloud's
outward normals as `normals=`. Given the cell, every source drops what the cell cannot
execute with the planner's own filter (`planning.deployability`, constants in
`PlannerOptions`), so the source and the planner agree on it.

- `model`: BiGraspFormer (`ModelGraspSource`).
- `analytic`: antipodal grasps on the cloud, DA2 pairing from the cloud; no network, no
  mesh, no true centre of mass: the real cell's network-free fallback.
- `oracle`: antipodal grasps on the simulator's true mesh, DA2 pairing with the true
  centre of mass: a reference for `cell dry-run`, refused by `cell run`.
"""

from __future__ import annotations

from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, cast

import numpy as np

import grasping
from cell.errors import RoutineError
from grasping.baselines import analytic_pairs
from grasping.candidates import GraspCandidates
from grasping.cloud_sampler import estimate_com, sample_cloud_antipodal
from grasping.refinement import refine_pairs
from grasping.sampler import AntipodalGrasps, sample_antipodal
from planning.deployability import GRASP_RULES, PAIR_RULES, grasp_checks, ik_reachable, select_deployable
from planning.planner_options import PlannerOptions
from planning.rejection import RejectionCode
from robots.cell_config import CellConfig

if TYPE_CHECKING:  # types only: the predictor module imports torch, sim_cell MuJoCo
    import trimesh

    from grasping.predictor import ArmFilter, GraspPredictor
    from sim_cell.objects.sim_object import SimObject

GRASP_SOURCES: tuple[str, ...] = ("model", "analytic", "oracle")
REAL_CELL_SOURCES: tuple[str, ...] = ("model", "analytic")
SIMULATION_ONLY_SOURCES: tuple[str, ...] = ("oracle",)
SAMPLE_OVERSHOOT = 1.5  # single grasps sampled per one wanted: the deployability filter drops some
PAIR_OVERSHOOT = 4  # pairs ranked per one wanted: the arms cannot share out all of them
SINGLE_GRASP_RULES = (RejectionCode.APPROACH_FROM_BELOW, RejectionCode.BELOW_TABLE, RejectionCode.OUT_OF_REACH)
"""What a sampled grasp must pass before pairing (the cloud rule comes with the pair filter)."""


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
    refine: bool | None = None  # snap the grasps onto the cloud (grasping.refinement); None: only a DETR head's
    max_refined_pairs: int | None = 48
    max_refine_tries: int = 256  # pairs tried at most: a cloud nothing snaps onto fails in seconds
    cell: CellConfig | None = None  # None: no deployability filter; else pairs beyond reach go before refining
    planner_options: PlannerOptions = PlannerOptions()  # the filter's constants
    predictor: GraspPredictor | None = field(default=None, repr=False)  # already loaded (else from `checkpoint`)

    def __post_init__(self) -> None:
        if self.predictor is None:
            self.predictor = grasping.load_model(self.checkpoint, self.device, views=self.views)
        if self.refine is None:  # anchored grasps execute as predicted; a DETR head's (the paper's) need the snap
            self.refine = not self.predictor.anchored

    def __call__(self, points: np.ndarray) -> GraspCandidates:
        return self.propose(points, self.top_k)

    def propose(self, points: np.ndarray, top_k: int | None) -> GraspCandidates:
        """The ranked pairs for `points` (N, 3) [m, world], at most `top_k` (None: all)."""
        predictor = cast("GraspPredictor", self.predictor)
        candidates = predictor.predict_candidates(points, top_k, self._arm_filter(points), self._viewpoints())
        if not self.refine:
            return self._deployable(candidates, points)
        # The snap moves a grasp a few cm at most: reach first, the rest after.
        candidates = self._deployable(candidates, points, self._single_rules())
        refined = refine_pairs(  # takes and gives BimanualGrasp lists (it does not keep `origin`)
            candidates.top(self.max_refine_tries).to_pairs(),
            points,
            max_pairs=None if self.max_refined_pairs is None else 2 * self.max_refined_pairs,
        )
        candidates = GraspCandidates.from_pairs(refined, "bigraspformer_refined")
        return self._deployable(candidates, points).top(self.max_refined_pairs)

    def _viewpoints(self) -> np.ndarray | None:
        """(2, 3) [m] where the cell's cameras stand (None without a cell)."""
        return None if self.cell is None else self.cell.camera_positions()

    def _single_rules(self) -> tuple[RejectionCode, ...]:
        """The rules the raw proposals must pass: all of them, or with refinement only the
        one a snap of a few centimetres cannot change (reach)."""
        return (RejectionCode.OUT_OF_REACH,) if self.refine else GRASP_RULES

    def _arm_filter(self, points: np.ndarray) -> ArmFilter | None:
        """Which arm can take each single proposal (`grasping.predictor.ArmFilter`), by the planner's
        rules and, without refinement, its IK test (`planning.deployability.ik_reachable`)."""
        if self.cell is None:
            return None
        cell, options, rules = self.cell, self.planner_options, self._single_rules()
        if self.refine:  # the snap moves grasps a few cm: only reach is worth judging before it
            return lambda poses, widths: grasp_checks(poses, widths, cell, points, options, rules).ok

        def executable(poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
            ok = grasp_checks(poses, widths, cell, points, options, rules).ok
            ok[ok.any(axis=1)] &= ik_reachable(poses[ok.any(axis=1)], cell, options)  # IK only where the rest pass
            return ok

        return executable

    def _deployable(self, candidates: GraspCandidates, points: np.ndarray,
                    rules: Collection[RejectionCode] = PAIR_RULES) -> GraspCandidates:  # fmt: skip
        """The rows the cell can execute (`planning.deployability`); all of them without a cell."""
        if self.cell is None:
            return candidates
        return select_deployable(candidates, self.cell, points, self.planner_options, rules)


@dataclass
class AnalyticGraspSource:
    """Network-free and cloud-only: antipodal grasps sampled on the registered cloud, paired
    by the DA2 quality computed from the cloud (`grasping.cloud_sampler`, `analytic_pairs`).

    Reads nothing but the cloud (no mesh, no true centre of mass), so it works on the
    real cell: the contacts are the sampler's point pairs, the normals the registration's
    (`normals=`, facing the camera that saw each point; without them PCA normals turned
    away from the centroid), the centre of mass the cloud's estimate (`estimate_com`).

    cell: the cell's layout (None: no deployability filter); the table top is z = 0.
    """

    n_grasps: int = 256
    n_pairs: int = 512
    seed: int = 0
    cell: CellConfig | None = None
    planner_options: PlannerOptions = PlannerOptions()
    uses_normals = True  # the routine hands it the registered cloud's normals

    def __call__(self, points: np.ndarray, normals: np.ndarray | None = None) -> GraspCandidates:
        rng = np.random.default_rng(self.seed)
        n_sampled = int(np.ceil(SAMPLE_OVERSHOOT * self.n_grasps))
        sampled = sample_cloud_antipodal(points, n_sampled, rng, normals=normals, table_z=0.0)
        return _pair_deployable(sampled, estimate_com(points), points, self, rng, "analytic")


@dataclass
class OracleGraspSource:
    """Simulation only (privileged): antipodal grasps sampled on the simulator's true mesh,
    paired by the DA2 quality with the true centre of mass (`grasping.sampler`).

    The reference the benchmark calls `oracle`; no real cell has a mesh of what lies on
    its table, so `cell run` refuses it.

    mesh_world: trimesh in the world frame; com_world (3,) [m].
    cell: the cell's layout (None: no deployability filter).
    """

    mesh_world: trimesh.Trimesh
    com_world: np.ndarray
    n_grasps: int = 256
    n_pairs: int = 512
    seed: int = 0
    cell: CellConfig | None = None
    planner_options: PlannerOptions = PlannerOptions()

    def __call__(self, points: np.ndarray) -> GraspCandidates:
        rng = np.random.default_rng(self.seed)
        sampled = sample_antipodal(self.mesh_world, int(np.ceil(SAMPLE_OVERSHOOT * self.n_grasps)), rng)
        return _pair_deployable(sampled, np.asarray(self.com_world, float), points, self, rng, "oracle")


def _pair_deployable(
    sampled: AntipodalGrasps,
    com: np.ndarray,
    points: np.ndarray,
    source: AnalyticGraspSource | OracleGraspSource,
    rng: np.random.Generator,
    name: str,
) -> GraspCandidates:
    """The grasps of `sampled` some arm can take (at most `source.n_grasps`), paired by DA2
    quality about `com`; with a cell, only the pairs the planner's filter lets through."""
    cell, options = source.cell, source.planner_options
    if len(sampled) and cell is not None:
        grasps = sampled.grasps
        usable = grasp_checks(grasps.poses, grasps.widths, cell, None, options, SINGLE_GRASP_RULES).ok.any(axis=1)
        sampled = sampled.select(np.flatnonzero(usable))
    if len(sampled) > source.n_grasps:
        sampled = sampled.select(np.sort(rng.choice(len(sampled), size=source.n_grasps, replace=False)))
    if len(sampled) < 2:
        return GraspCandidates.empty(name)
    wanted = source.n_pairs if cell is None else PAIR_OVERSHOOT * source.n_pairs
    pairs = analytic_pairs(sampled.grasps, com, sampled.contacts, sampled.normals, wanted, source=name)
    if cell is not None and len(pairs):
        pairs = select_deployable(pairs, cell, points, options)
    return pairs.top(source.n_pairs)


def analytic_source_for(
    cell_config: CellConfig | None = None, seed: int = 0, planner_options: PlannerOptions = PlannerOptions()
) -> AnalyticGraspSource:
    """The cloud-only analytic source for the cell `cell_config`."""
    return AnalyticGraspSource(seed=seed, cell=cell_config, planner_options=planner_options)


def oracle_source_for(
    obj: SimObject,
    T_world_object: np.ndarray,
    cell_config: CellConfig | None = None,
    seed: int = 0,
    planner_options: PlannerOptions = PlannerOptions(),
) -> OracleGraspSource:
    """The simulation-only oracle source for a `SimObject` at `T_world_object` in the cell `cell_config`."""
    T = np.asarray(T_world_object, float)
    com_world = T[:3, :3] @ obj.com + T[:3, 3]
    return OracleGraspSource(
        obj.mesh_in_world(T), com_world, seed=seed, cell=cell_config, planner_options=planner_options
    )


def model_checkpoint_available(checkpoint: str | Path | None = None) -> bool:
    """Whether the checkpoint (default: the shipped one) exists."""
    if checkpoint is not None:
        return Path(checkpoint).is_file()
    try:
        from grasping.predictor import default_checkpoint_path  # only when asked: it imports torch
    except ImportError:
        return False
    return default_checkpoint_path().is_file()


def check_source_name(name: str) -> str:
    if name not in GRASP_SOURCES + ("auto",):
        raise RoutineError(f"grasp source {name!r} does not exist. Available: {list(GRASP_SOURCES + ('auto',))}")
    return name


def check_real_cell_source(name: str) -> str:
    """`name` if the real cell can use it (`REAL_CELL_SOURCES`), else a `RoutineError` saying why not."""
    if name in SIMULATION_ONLY_SOURCES:
        raise RoutineError(
            f"grasp source {name!r} reads the simulator's true mesh and centre of mass: it exists in simulation only "
            f"(cell dry-run). On the real cell use one of {list(REAL_CELL_SOURCES)}"
        )
    if name not in REAL_CELL_SOURCES:
        raise RoutineError(
            f"grasp source {name!r} does not exist. Available on the real cell: {list(REAL_CELL_SOURCES)}"
        )
    return name
