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

GRASP_SOURCES: tuple[str, ...] = ("model", "analytic")


@dataclass
class ModelGraspSource:
    """BiGraspFormer (`grasping.load_model`) on the registered cloud.

    checkpoint: a checkpoint file (None: the shipped one). top_k: pairs kept.
    """

    checkpoint: str | Path | None = None
    top_k: int | None = 64
    device: str = "cpu"

    def __post_init__(self) -> None:
        import grasping

        self.predictor = grasping.load_model(self.checkpoint, self.device)

    def __call__(self, points: np.ndarray) -> list[BimanualGrasp]:
        return self.predictor.predict(points, top_k=self.top_k)


@dataclass
class AnalyticGraspSource:
    """Antipodal grasps sampled on a known mesh, paired by the analytic DA2 quality.

    For the simulated cell (the mesh and centre of mass are the simulator's truth) and
    for tests: the routine can run end to end without a trained network.

    mesh_world: trimesh in the world frame; com_world (3,) [m].
    """

    mesh_world: Any
    com_world: np.ndarray
    n_grasps: int = 256
    n_pairs: int = 512
    seed: int = 0

    def __call__(self, points: np.ndarray) -> list[BimanualGrasp]:
        from grasping.baselines import analytic_pairs
        from grasping.sampler import sample_antipodal

        rng = np.random.default_rng(self.seed)
        sampled = sample_antipodal(self.mesh_world, self.n_grasps, rng)
        if len(sampled) < 2:
            return []
        return analytic_pairs(sampled.grasps, np.asarray(self.com_world, float), sampled.contacts, sampled.normals, self.n_pairs)


def analytic_source_for(obj: Any, T_world_object: np.ndarray, seed: int = 0) -> AnalyticGraspSource:
    """The analytic source for a `SimObject` at `T_world_object`."""
    T = np.asarray(T_world_object, float)
    return AnalyticGraspSource(obj.mesh_in_world(T), T[:3, :3] @ obj.com + T[:3, 3], seed=seed)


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
