"""Where the routine's ranked pairs come from: the network, the cloud-only analytic source, or
(in simulation only) the oracle.

A grasp source is a callable `(points (N, 3) world [m]) -> GraspCandidates`, best first
(`cell.pick_lift.GraspSource`); one with `uses_normals` also takes the registered cloud's
outward normals as `normals=`.

- `model`: BiGraspFormer (`ModelGraspSource`).
- `analytic`: antipodal grasps on the cloud, DA2 pairing from the cloud; no network, no
  mesh, no true centre of mass: the real cell's network-free fallback.
- `oracle`: antipodal grasps on the simulator's true mesh, DA2 pairing with the true
  centre of mass: a reference for `cell dry-run`, refused by `cell run`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from cell.errors import RoutineError
from grasping.baselines import analytic_pairs
from grasping.candidates import GraspCandidates
from grasping.cloud_sampler import estimate_com, sample_cloud_antipodal
from grasping.grasp import BimanualGrasp
from grasping.gripper_collision import lowest_box_z
from grasping.sampler import AntipodalGrasps, sample_antipodal
from robots import robotiq_2f140 as gripper
from robots import ur5e

GRASP_SOURCES: tuple[str, ...] = ("model", "analytic", "oracle")
REAL_CELL_SOURCES: tuple[str, ...] = ("model", "analytic")
SIMULATION_ONLY_SOURCES: tuple[str, ...] = ("oracle",)
SAMPLE_OVERSHOOT = 1.5  # single grasps sampled per one wanted: the deployability filter drops some
PAIR_OVERSHOOT = 4  # pairs ranked per one wanted: the arms cannot share out all of them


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

    def __call__(self, points: np.ndarray) -> GraspCandidates:
        pairs = self.predictor.predict(points, top_k=self.top_k)
        if self.shoulders is not None:
            pairs = [p for p in pairs if self._reachable(p)]
        if not self.refine:
            return GraspCandidates.from_pairs(pairs, "model")
        from grasping.refinement import refine_pairs

        refined = refine_pairs(
            pairs[: self.max_refine_tries],
            points,
            max_pairs=None if self.max_refined_pairs is None else 2 * self.max_refined_pairs,
        )
        if self.shoulders is not None:  # the snap may have moved a grasp out of reach
            refined = [p for p in refined if self._reachable(p)]
        return GraspCandidates.from_pairs(refined[: self.max_refined_pairs], "model")

    def _reachable(self, pair: BimanualGrasp) -> bool:
        """Whether one arm can reach each grasp, the two arms taking different grasps."""
        # The planner's reach test is on the tool flange, FLANGE_TO_BASE behind the grasp.
        positions = np.stack([g.position - gripper.FLANGE_TO_BASE * g.approach for g in (pair.first, pair.second)])
        d = np.linalg.norm(positions[:, None] - np.asarray(self.shoulders)[None], axis=-1)  # (grasp, arm)
        ok = d <= self.reach
        return bool((ok[0, 0] and ok[1, 1]) or (ok[0, 1] and ok[1, 0]))


def reachable_pairs(
    candidates: GraspCandidates, shoulders: np.ndarray, reach: float = 0.95, min_outward: float = -0.2
) -> np.ndarray:
    """(M,) mask of pairs one arm can reach each grasp of, the two arms taking different grasps.

    An arm can take a grasp when its tool flange (FLANGE_TO_BASE behind the grasp origin,
    as `ModelGraspSource._reachable`) lies within `reach` [m] of its shoulder (2, 3), and
    the approach does not point back at the shoulder (cosine between the approach and the
    shoulder-to-grasp direction at least `min_outward`: a UR5e cannot fold its wrist round
    to come at a grasp from the far side).
    """
    position = candidates.poses[:, :, :3, 3]  # (M, 2, 3)
    approach = candidates.poses[:, :, :3, 2]
    offset = position[:, :, None] - np.asarray(shoulders)[None, None]  # (M, grasp, arm, 3)
    outward = np.einsum("mgi,mgai->mga", approach, offset) / np.maximum(np.linalg.norm(offset, axis=-1), 1e-9)
    flange = position - gripper.FLANGE_TO_BASE * approach
    near = np.linalg.norm(flange[:, :, None] - np.asarray(shoulders)[None, None], axis=-1) <= reach
    ok = near & (outward >= min_outward)  # (M, grasp, arm)
    return (ok[:, 0, 0] & ok[:, 1, 1]) | (ok[:, 0, 1] & ok[:, 1, 0])


def deployable(
    poses: np.ndarray,
    widths: np.ndarray,
    shoulders: np.ndarray | None = None,
    reach: float = 0.9,
    max_approach_z: float = 0.2,
    table_clearance: float = 0.005,
) -> np.ndarray:
    """(N,) mask of single grasps (T_world_grasp (N, 4, 4), widths (N,) [m]) the cell can execute.

    Dropped: grasps approaching from below (approach z component above `max_approach_z`),
    grippers dipping into the table (lowest box corner under `table_clearance` [m]), and,
    with `shoulders` (2, 3) [m], grasp origins beyond `reach` [m] of both shoulders.
    """
    keep = poses[:, 2, 2] <= max_approach_z
    keep &= lowest_box_z(poses, widths) >= table_clearance
    if shoulders is not None:
        d = np.linalg.norm(poses[:, None, :3, 3] - np.asarray(shoulders)[None], axis=-1)  # (N, 2)
        keep &= d.min(axis=1) <= reach
    return keep


@dataclass
class AnalyticGraspSource:
    """Network-free and cloud-only: antipodal grasps sampled on the registered cloud, paired
    by the DA2 quality computed from the cloud (`grasping.cloud_sampler`, `analytic_pairs`).

    Reads nothing but the cloud (no mesh, no true centre of mass), so it works on the
    real cell: the contacts are the sampler's point pairs, the normals the registration's
    (`normals=`, facing the camera that saw each point; without them PCA normals turned
    away from the centroid), the centre of mass the cloud's estimate (`estimate_com`).
    Single grasps the cell cannot use are dropped before pairing (`deployable`).

    shoulders: (2, 3) [m] shoulder positions of the arms (None: no reach filter).
    table_z: [m] the table top in the cloud's frame.
    """

    n_grasps: int = 256
    n_pairs: int = 512
    seed: int = 0
    shoulders: np.ndarray | None = None
    table_z: float = 0.0
    uses_normals = True  # the routine hands it the registered cloud's normals

    def __call__(self, points: np.ndarray, normals: np.ndarray | None = None) -> GraspCandidates:
        rng = np.random.default_rng(self.seed)
        sampled = sample_cloud_antipodal(
            points, int(np.ceil(SAMPLE_OVERSHOOT * self.n_grasps)), rng, normals=normals, table_z=self.table_z
        )
        return _pair_deployable(sampled, estimate_com(points), self.shoulders, self.n_grasps, self.n_pairs, rng, "analytic")


@dataclass
class OracleGraspSource:
    """Simulation only (privileged): antipodal grasps sampled on the simulator's true mesh,
    paired by the DA2 quality with the true centre of mass (`grasping.sampler`).

    The reference the benchmark calls `oracle`; no real cell has a mesh of what lies on
    its table, so `cell run` refuses it.

    mesh_world: trimesh in the world frame; com_world (3,) [m].
    shoulders: (2, 3) [m] shoulder positions of the arms (None: no reach filter).
    """

    mesh_world: Any
    com_world: np.ndarray
    n_grasps: int = 256
    n_pairs: int = 512
    seed: int = 0
    shoulders: np.ndarray | None = None

    def __call__(self, points: np.ndarray) -> GraspCandidates:
        rng = np.random.default_rng(self.seed)
        sampled = sample_antipodal(self.mesh_world, int(np.ceil(SAMPLE_OVERSHOOT * self.n_grasps)), rng)
        com = np.asarray(self.com_world, float)
        return _pair_deployable(sampled, com, self.shoulders, self.n_grasps, self.n_pairs, rng, "oracle")


def _pair_deployable(
    sampled: AntipodalGrasps,
    com: np.ndarray,
    shoulders: np.ndarray | None,
    n_grasps: int,
    n_pairs: int,
    rng: np.random.Generator,
    source: str,
) -> GraspCandidates:
    """The deployable grasps of `sampled` (at most `n_grasps`) paired by DA2 quality about `com`;
    with `shoulders`, only pairs the two arms can share out (`reachable_pairs`)."""
    if len(sampled):
        sampled = sampled.select(np.flatnonzero(deployable(sampled.grasps.poses, sampled.grasps.widths, shoulders)))
    if len(sampled) > n_grasps:
        sampled = sampled.select(np.sort(rng.choice(len(sampled), size=n_grasps, replace=False)))
    if len(sampled) < 2:
        return GraspCandidates.empty(source)
    wanted = n_pairs if shoulders is None else PAIR_OVERSHOOT * n_pairs
    pairs = analytic_pairs(sampled.grasps, com, sampled.contacts, sampled.normals, wanted, source=source)
    if shoulders is not None:
        pairs = pairs[reachable_pairs(pairs, shoulders)]
    return pairs.top(n_pairs)


def shoulder_positions(cell_config: Any) -> np.ndarray:
    """(2, 3) [m] the arms' shoulder joints (base + the first DH offset), left then right."""
    return np.array([(arm.T_world_base @ np.array([0.0, 0.0, ur5e.DH_D[0], 1.0]))[:3] for arm in cell_config.arms])


def analytic_source_for(cell_config: Any = None, seed: int = 0) -> AnalyticGraspSource:
    """The cloud-only analytic source for the cell `cell_config` (its arms' reach)."""
    shoulders = None if cell_config is None else shoulder_positions(cell_config)
    return AnalyticGraspSource(seed=seed, shoulders=shoulders)


def oracle_source_for(obj: Any, T_world_object: np.ndarray, cell_config: Any = None, seed: int = 0) -> OracleGraspSource:
    """The simulation-only oracle source for a `SimObject` at `T_world_object` in the cell `cell_config`."""
    T = np.asarray(T_world_object, float)
    shoulders = None if cell_config is None else shoulder_positions(cell_config)
    return OracleGraspSource(obj.mesh_in_world(T), T[:3, :3] @ obj.com + T[:3, 3], seed=seed, shoulders=shoulders)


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


def check_real_cell_source(name: str) -> str:
    """`name` if the real cell can use it (`REAL_CELL_SOURCES`), else a `RoutineError` saying why not."""
    if name in SIMULATION_ONLY_SOURCES:
        raise RoutineError(
            f"grasp source {name!r} reads the simulator's true mesh and centre of mass: it exists in simulation only "
            f"(cell dry-run). On the real cell use one of {list(REAL_CELL_SOURCES)}"
        )
    if name not in REAL_CELL_SOURCES:
        raise RoutineError(f"grasp source {name!r} does not exist. Available on the real cell: {list(REAL_CELL_SOURCES)}")
    return name
