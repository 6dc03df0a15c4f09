"""One object as the trainer sees it, independent of the file format it came from."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from grasping.dense_labels import DenseLabels, LabelPairs, PairOutcomes


@dataclass(frozen=True)
class TrainingObject:
    """An object's observation and labels.

    Attributes:
        name: unique object name (keys the pair-matcher cache).
        cloud: (N, 3) observed points in the world frame [m].
        single_poses: (G, 4, 4) T_world_grasp of the labelled single grasps.
        single_widths: (G,) [m].
        pair_poses: (P, 2, 4, 4) T_world_grasp of the annotated bimanual pairs.
        pair_widths: (P, 2) [m].
        pair_quality: (P,) bimanual quality in [0, 1].
        mesh_vertices: (V, 3) in the object frame [m].
        mesh_faces: (F, 3) int.
        com: (3,) centre of mass in the object frame [m].
        T_world_object: (4, 4) the object's pose on the table.
        cloud_camera: (N,) index of the camera that saw each cloud point (None: unknown).
        dense_index: (L,) indices into `cloud` of the densely labelled points (None: no
            dense labels; only the DETR heads can train on such an object).
        dense_labels: their labels (object frame); dense_pairs: scored pairs of them;
        dense_outcomes: simulated lifts of some of those pairs (None: not simulated).
    """

    name: str
    cloud: np.ndarray
    single_poses: np.ndarray
    single_widths: np.ndarray
    pair_poses: np.ndarray
    pair_widths: np.ndarray
    pair_quality: np.ndarray
    mesh_vertices: np.ndarray
    mesh_faces: np.ndarray
    com: np.ndarray
    T_world_object: np.ndarray
    cloud_camera: np.ndarray | None = None
    dense_index: np.ndarray | None = None
    dense_labels: DenseLabels | None = None
    dense_pairs: LabelPairs | None = None
    dense_outcomes: PairOutcomes | None = None

    @property
    def has_dense_labels(self) -> bool:
        return self.dense_index is not None
