"""A stand-in for `grasping.GraspPredictor` at its output: fixed candidates, whatever the cloud."""

from __future__ import annotations

import numpy as np

from grasping.candidates import GraspCandidates
from grasping.predictor import ArmFilter


class FixedPredictor:
    """`predict_candidates` answering with `candidates`; the arm filter is applied to the
    single grasps as the anchored heads apply it (a pair stays if some assignment passes)."""

    anchored = True  # its grasps are used as given (no snap onto the cloud), as the anchored heads' are

    def __init__(self, candidates: GraspCandidates) -> None:
        self.candidates = candidates

    def predict_candidates(self, points: np.ndarray, n_pairs: int | None = None,
                           arm_filter: ArmFilter | None = None,
                           viewpoints: np.ndarray | None = None) -> GraspCandidates:  # fmt: skip
        c = self.candidates
        if arm_filter is not None and len(c):
            ok = np.asarray(arm_filter(c.poses.reshape(-1, 4, 4), c.widths.reshape(-1))).reshape(
                -1, 2, 2
            )  # (pair, grasp, arm)
            c = c[(ok[:, 0, 0] & ok[:, 1, 1]) | (ok[:, 0, 1] & ok[:, 1, 0])]
        return c.top(n_pairs)
