"""Physics labels: simulated lifts of some of an object's densely labelled pairs.

The DA2 quality ranks bimanual pairs by contact geometry; whether a pair really lifts
the object also depends on slip under the object's weight, its torque about the
grippers and how the fingers meet the surface. So, beyond the paper, a few of each
object's scored label pairs are tried in the trial simulator (`sim_cell.grasp_trial`,
the object resting on the table at its dataset pose), and the network's ranking can
learn the outcome:

1. `n_pairs` pairs of the object's dense pair table: half drawn among the best quarter by
   DA2 quality (where the ranking's top is decided), half from all of them;
2. each grasp of a pair takes one of its anchor's valid rotations at random, opened by
   the deployed width margin (`grasping.predictor.DEFAULT_WIDTH_MARGIN`) like the
   network's grasps;
3. one trial each in the normal condition; the outcome (lifted or not) is the label.

Everything is seeded by the object's generator, so a file does not depend on workers.
"""

from __future__ import annotations

import numpy as np

from grasping.candidates import GraspCandidates
from grasping.dataset import DenseRecord
from grasping.dense_labels import PairOutcomes, label_poses
from grasping.predictor import DEFAULT_WIDTH_MARGIN
from robots import robotiq_2f140 as gripper
from sim_cell.grasp_trial import LABEL_PARAMS, TrialRunner


def choose_pairs(quality: np.ndarray, n_pairs: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of up to `n_pairs` pairs: half among the best quarter by quality, half from all."""
    P = len(quality)
    if P == 0 or n_pairs <= 0:
        return np.zeros(0, np.int64)
    best = np.argsort(-quality, kind="stable")[: max(1, P // 4)]
    n_best = min(len(best), (n_pairs + 1) // 2)
    top = rng.choice(best, size=n_best, replace=False)
    rest = np.setdiff1d(np.arange(P), top)
    anywhere = rng.choice(rest, size=min(len(rest), n_pairs - n_best), replace=False)
    return np.sort(np.concatenate([top, anywhere]).astype(np.int64))


def trial_candidates(
    dense: DenseRecord, chosen: np.ndarray, T_world_object: np.ndarray, rng: np.random.Generator
) -> tuple[GraspCandidates, np.ndarray]:
    """The chosen pairs as world-frame candidates, with the rotation (P, 2) each grasp took."""
    labels = dense.labels
    ends = np.stack([dense.pairs.i[chosen], dense.pairs.j[chosen]], axis=1)  # (P, 2) label indices
    valid = labels.valid[ends]  # (P, 2, R)
    # a random valid rotation per grasp: the largest of random keys over the valid ones
    rotation = np.where(valid, rng.random(valid.shape), -1.0).argmax(axis=2)
    poses = label_poses(labels.contact[ends.ravel()], labels.partner[ends.ravel()], labels.rotations)
    poses = poses[np.arange(len(poses)), rotation.ravel()].reshape(-1, 2, 4, 4)
    widths = np.minimum(labels.width[ends] + 2 * DEFAULT_WIDTH_MARGIN, gripper.MAX_OPENING)
    return GraspCandidates(T_world_object @ poses, widths, dense.pairs.quality[chosen], "labels"), rotation


def physics_labels(
    obj: object,
    T_world_object: np.ndarray,
    dense: DenseRecord,
    n_pairs: int,
    rng: np.random.Generator,
    runner: TrialRunner | None = None,
) -> PairOutcomes:
    """Trials of `n_pairs` of the object's dense pairs (module docstring)."""
    chosen = choose_pairs(dense.pairs.quality, n_pairs, rng)
    if len(chosen) == 0:
        return PairOutcomes(chosen, np.zeros((0, 2), np.int64), np.zeros(0, bool))
    candidates, rotation = trial_candidates(dense, chosen, T_world_object, rng)
    if runner is None:
        with TrialRunner(1) as local:
            results = local.run(obj, T_world_object, candidates, "normal", LABEL_PARAMS)
    else:
        results = runner.run(obj, T_world_object, candidates, "normal", LABEL_PARAMS)
    return PairOutcomes(chosen, rotation, np.array([r.success for r in results], bool))
