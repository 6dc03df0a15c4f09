"""The benchmark's methods: each an adapter `propose(cloud_world, context) -> GraspCandidates`.

Every method gets the same observed cloud (`cell.evaluation.observation`: points (N, 3)
in the world frame, the object resting on the table) and a `MethodContext` with what the
cameras also gave (outward normals), the table height and the request (how many ranked
pairs, how many single grasps, a seed). It returns at most `n_pairs` pairs in the world
frame, best first.

- `bigraspformer`, `bigraspformer_refined`, `bigraspformer_cell`: the network on the
  cloud (`GraspPredictor.predict`); the second with its pairs snapped onto the cloud
  (`grasping.refinement`, the cell's way for a DETR-head checkpoint); the third the grasp
  source the cell deploys (`cell.grasp_sources.ModelGraspSource` with the cell's layout:
  the planner's deployability rules and IK test before pairing, `MethodContext.cell`).
- `analytic`, `distance`, `approach`, `random`: the cloud-only antipodal sampler
  (`grasping.cloud_sampler`, one sampling per object, shared) paired by a baseline rule
  (`grasping.baselines`); `analytic` scores pairs with the DA2 quality from the cloud
  (contacts = the sampler's point pairs, normals the cloud's, com = `estimate_com`).
- `oracle` (privileged): today's mesh-based method, kept as a reference: antipodal grasps
  sampled on the true mesh (free of the table), paired by the DA2 quality with the mesh's
  exact contacts and the true centre of mass. Only it reads `context.truth`.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol, TypeVar, cast

import numpy as np
import trimesh

import grasping
from cell.errors import EvaluationError
from cell.grasp_sources import ModelGraspSource
from grasping.baselines import analytic_pairs, baseline_pairs
from grasping.candidates import GraspCandidates
from grasping.cloud_sampler import TABLE_CLEARANCE, sample_cloud_antipodal
from grasping.gripper_collision import lowest_box_z
from grasping.outcome_ranker import ranker_path, weights_fingerprint
from grasping.refinement import refine_pairs
from grasping.sampler import sample_antipodal
from robots.cell_config import CellConfig

if TYPE_CHECKING:  # a type only: the predictor module imports torch
    from grasping.predictor import GraspPredictor

T = TypeVar("T")

NETWORK_METHODS: tuple[str, ...] = ("bigraspformer", "bigraspformer_refined", "bigraspformer_cell")
CLOUD_METHODS: tuple[str, ...] = ("analytic", "distance", "approach", "random")
PRIVILEGED_METHODS: tuple[str, ...] = ("oracle",)
METHODS: tuple[str, ...] = NETWORK_METHODS + CLOUD_METHODS + PRIVILEGED_METHODS
"""`bigraspformer_refined`: its pairs snapped onto the cloud by `grasping.refinement` (pairs
it cannot snap are dropped, so it may rank fewer); `bigraspformer_cell`: only pairs the
cell's arms can take (so it may rank fewer)."""
ORACLE_OVERSAMPLE = 1.5  # mesh grasps sampled per wanted one: some are lost to the table


class MethodUnavailable(EvaluationError):
    """A method cannot run here (e.g. no network checkpoint)."""


@dataclass(frozen=True, eq=False)
class GroundTruth:
    """What only the simulator knows, for the privileged `oracle`: the mesh and com, world frame."""

    mesh_world: trimesh.Trimesh
    com_world: np.ndarray


@dataclass(eq=False)
class MethodContext:
    """What a method may use besides the cloud, for one object.

    normals: (N, 3) the cloud's outward normals (perception's). table_z: [m] the table top.
    n_pairs: ranked pairs asked for. n_single: single grasps a pairing baseline pairs.
    seed: the object's seed. truth: privileged, read by the oracle alone. cell: the
    layout the cloud was seen in (its arms' reach, for `bigraspformer_cell`).
    Work shared between methods (the cloud sampler's grasps) is computed once by
    `shared`; `reused_seconds` is what a method was spared by it, added to its time.
    """

    normals: np.ndarray
    n_pairs: int
    n_single: int
    seed: int
    table_z: float = 0.0
    truth: GroundTruth | None = field(default=None, repr=False)
    cell: CellConfig | None = field(default=None, repr=False)
    reused_seconds: float = 0.0
    _shared: dict[str, tuple[object, float]] = field(default_factory=dict, repr=False)

    def shared(self, key: str, compute: Callable[[], T]) -> T:
        """`compute()`'s value, computed the first time it is asked for under `key`."""
        if key in self._shared:
            value, seconds = self._shared[key]
            self.reused_seconds += seconds
            return cast(T, value)
        t0 = time.perf_counter()
        value = compute()
        self._shared[key] = (value, time.perf_counter() - t0)
        return value


class Method(Protocol):
    """A grasp method under test. `fingerprint` joins the records' settings key (weights' hash)."""

    name: str
    privileged: bool
    fingerprint: str

    def propose(self, cloud_world: np.ndarray, context: MethodContext) -> GraspCandidates: ...


class CloudPairingMethod:
    """A pairing baseline on the cloud-only sampler's grasps (never reads the mesh)."""

    privileged = False
    fingerprint = ""

    def __init__(self, name: str) -> None:
        if name not in CLOUD_METHODS:
            raise EvaluationError(f"cloud pairing {name!r} is unknown. Available: {list(CLOUD_METHODS)}")
        self.name = name

    def propose(self, cloud_world: np.ndarray, context: MethodContext) -> GraspCandidates:
        sampled = context.shared(
            "cloud_grasps",
            lambda: sample_cloud_antipodal(
                cloud_world, context.n_single, np.random.default_rng(context.seed), normals=context.normals,
                table_z=context.table_z,
            ),
        )  # fmt: skip
        if len(sampled) < 2:
            return GraspCandidates.empty(self.name)
        return baseline_pairs(
            self.name, sampled.grasps, cloud_world, np.random.default_rng(context.seed + 1), context.n_pairs,
            contacts=sampled.contacts, normals=sampled.normals,
        )  # fmt: skip


class OracleMethod:
    """Privileged: antipodal grasps on the true mesh (table-free), DA2 pairs with the true com."""

    name = "oracle"
    privileged = True
    fingerprint = ""

    def propose(self, cloud_world: np.ndarray, context: MethodContext) -> GraspCandidates:
        truth = context.truth
        if truth is None:
            raise EvaluationError("the oracle needs the object's true mesh and com (MethodContext.truth)")
        rng = np.random.default_rng(context.seed)
        found = sample_antipodal(truth.mesh_world, int(np.ceil(ORACLE_OVERSAMPLE * context.n_single)), rng)
        if len(found):
            free = clear_of_table(found.grasps.poses, found.grasps.widths, context.table_z)
            found = found.select(np.flatnonzero(free))
        if len(found) > context.n_single:
            found = found.select(np.sort(rng.choice(len(found), size=context.n_single, replace=False)))
        if len(found) < 2:
            return GraspCandidates.empty(self.name)
        return analytic_pairs(
            found.grasps, truth.com_world, found.contacts, found.normals, context.n_pairs, source=self.name
        )


class NetworkMethod:
    """BiGraspFormer through its predictor (`GraspPredictor.predict`), optionally refined onto the cloud."""

    privileged = False

    def __init__(self, name: str, predictor: GraspPredictor, fingerprint: str) -> None:
        if name not in NETWORK_METHODS:
            raise EvaluationError(f"network method {name!r} is unknown. Available: {list(NETWORK_METHODS)}")
        self.name = name
        self.predictor = predictor
        self.fingerprint = fingerprint

    def propose(self, cloud_world: np.ndarray, context: MethodContext) -> GraspCandidates:
        if self.name == "bigraspformer_cell":
            if context.cell is None:
                raise EvaluationError("bigraspformer_cell needs the cell's layout (MethodContext.cell)")
            source = ModelGraspSource(cell=context.cell, predictor=self.predictor)
            return source.propose(cloud_world, context.n_pairs).top(context.n_pairs)
        if self.name == "bigraspformer_refined":  # the snap moves grasps: the table is judged after it
            pairs = refine_pairs(self.predictor.predict(cloud_world, top_k=context.n_pairs), cloud_world)
            return GraspCandidates.from_pairs(pairs, self.name).top(context.n_pairs)
        above_table = table_filter(context.table_z)
        viewpoints = None if context.cell is None else context.cell.camera_positions()
        candidates = self.predictor.predict_candidates(cloud_world, context.n_pairs, above_table, viewpoints)
        return candidates.top(context.n_pairs)


def clear_of_table(poses: np.ndarray, widths: np.ndarray, table_z: float) -> np.ndarray:
    """(N,) whether each gripper (poses (N, 4, 4), widths (N,)) stays `TABLE_CLEARANCE` above
    the table top at `table_z` [m]: the rule every method's grasps keep."""
    return lowest_box_z(poses, widths) >= table_z + TABLE_CLEARANCE


def table_filter(table_z: float) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
    """An arm filter (`grasping.predictor.ArmFilter`) passing the grasps whose gripper stays
    `TABLE_CLEARANCE` above the table top at `table_z` [m] (either arm): the rule every
    cloud method's sampler applies, so the network is not paired into the table either."""

    def above(poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
        return np.repeat(clear_of_table(poses, widths, table_z)[:, None], 2, axis=1)

    return above


def checkpoint_fingerprint(checkpoint: str | None) -> str:
    """A short hash of the checkpoint file's bytes (and of its outcome ranker's, where it has
    one), so records of other weights or another ranking are not resumed."""
    if checkpoint is None:
        from grasping.predictor import default_checkpoint_path  # only for the network: it imports torch

        path = default_checkpoint_path()
    else:
        path = Path(checkpoint)
    ranker = ranker_path(path)
    return weights_fingerprint(path) + (f"+{weights_fingerprint(ranker)}" if ranker.is_file() else "")


def load_predictor(checkpoint: str | None) -> tuple[GraspPredictor, str]:
    """(the network's predictor, its weights' fingerprint), or `MethodUnavailable`."""
    try:
        predictor = grasping.load_model(checkpoint)
    except Exception as error:
        raise MethodUnavailable(f"bigraspformer: cannot load the checkpoint ({error})") from error
    return predictor, checkpoint_fingerprint(checkpoint)


def build_methods(
    names: list[str],
    checkpoint: str | None = None,
    predictor: GraspPredictor | None = None,
    warn: Callable[[str], None] = lambda message: None,
) -> list[Method]:
    """The adapters for `names` (subset of `METHODS`), in order; network methods whose weights
    cannot be loaded are left out with a warning. `predictor`: an already loaded one."""
    unknown = [m for m in names if m not in METHODS]
    if unknown or not names:
        raise EvaluationError(f"unknown methods {unknown}. Available methods: {list(METHODS)}")
    network: tuple[GraspPredictor, str] | None = None
    if any(m in NETWORK_METHODS for m in names):
        try:
            network = (predictor, "injected") if predictor is not None else load_predictor(checkpoint)
        except MethodUnavailable as error:
            warn(str(error))
    methods: list[Method] = []
    for name in names:
        if name in NETWORK_METHODS:
            if network is not None:
                methods.append(NetworkMethod(name, *network))
        elif name in CLOUD_METHODS:
            methods.append(CloudPairingMethod(name))
        else:
            methods.append(OracleMethod())
    return methods
