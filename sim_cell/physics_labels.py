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
   the deployed width margin (`grasping.pair_selection.DEFAULT_WIDTH_MARGIN`) like the
   network's grasps;
3. one trial each in the normal condition; the outcome (lifted or not) is the label, and
   the width margin is recorded with the outcomes: files labelled with another margin
   than the deployed one are labelled again (`add_outcomes`).

Everything is seeded by the object's generator, so a file does not depend on workers.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from grasping.candidates import GraspCandidates
from grasping.dataset import DenseRecord
from grasping.dense_labels import PairOutcomes, label_poses
from grasping.pair_selection import DEFAULT_WIDTH_MARGIN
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
        return PairOutcomes(chosen, np.zeros((0, 2), np.int64), np.zeros(0, bool), DEFAULT_WIDTH_MARGIN)
    candidates, rotation = trial_candidates(dense, chosen, T_world_object, rng)
    if runner is None:
        with TrialRunner(1) as local:
            results = local.run(obj, T_world_object, candidates, "normal", LABEL_PARAMS)
    else:
        results = runner.run(obj, T_world_object, candidates, "normal", LABEL_PARAMS)
    return PairOutcomes(chosen, rotation, np.array([r.success for r in results], bool), DEFAULT_WIDTH_MARGIN)


def add_outcomes(
    folder: str | Path, n_pairs: int, workers: int = 1, progress: bool = True, mesh_dir: str | Path | None = None
) -> int:
    """Add simulated lifts to every object file of a dataset folder that has dense labels
    but no lifts, or lifts simulated with another width margin than the deployed one
    (`is_current`); files rewritten atomically, resumable. Returns how many were labelled.

    mesh_dir: the `--mesh-dir` the folder was made from (its objects are those meshes);
    without it, files of mesh objects are left as they are.
    """
    from tqdm import tqdm

    from sim_cell.dataset_generation import find_meshes  # it imports this module

    folder = Path(folder)
    files = sorted(folder.glob("object_*.h5"))
    meshes = None if mesh_dir is None else tuple(str(p) for p in find_meshes(mesh_dir))
    tasks = [(str(path), int(n_pairs), meshes) for path in files]
    done = 0
    bar = tqdm(total=len(tasks), desc="outcomes", unit="obj", disable=not progress)
    if workers <= 1:
        results = map(_add_to_file, tasks)
        for added in results:
            done += added
            bar.update(1)
    else:
        import multiprocessing

        with multiprocessing.get_context("spawn").Pool(workers) as pool:
            for added in pool.imap_unordered(_add_to_file, tasks):
                done += added
                bar.update(1)
    bar.close()
    return done


def is_current(outcomes: PairOutcomes | None) -> bool:
    """Whether `outcomes` were simulated with the deployed width margin."""
    margin = None if outcomes is None else outcomes.width_margin
    return margin is not None and abs(margin - DEFAULT_WIDTH_MARGIN) < 1e-9


def _add_to_file(task: tuple[str, int, tuple[str, ...] | None]) -> bool:
    from dataclasses import replace

    from grasping.dataset import read_object_file, write_object_file
    from sim_cell.dataset_generation import DatasetGenerationError, make_dataset_object, with_outcomes

    path, n_pairs, meshes = Path(task[0]), task[1], task[2]
    record = read_object_file(path)
    if record.dense is None or is_current(record.dense.outcomes) or record.seed is None:
        return False
    index = int(path.stem.split("_")[-1])
    mesh_paths = None
    if not record.object_file.endswith(".procedural"):
        if meshes is None:
            return False  # a mesh object, and its mesh folder is not known
        mesh_paths = [Path(m) for m in meshes]
        made_from = mesh_paths[index % len(mesh_paths)].name
        if made_from != record.object_file:
            raise DatasetGenerationError(
                f"{path.name} was made from {record.object_file!r}, but the mesh folder gives it {made_from!r}: "
                "not the folder (or not all of the files) it was made from"
            )
    obj = make_dataset_object(index, record.seed, mesh_paths)
    dense = with_outcomes(obj, record.T_world_object, record.dense, index, record.seed, n_pairs)
    write_object_file(path, replace(record, dense=dense))
    return True


def main(argv: list[str] | None = None) -> int:
    import argparse

    from sim_cell.dataset_generation import DatasetGenerationError  # it imports this module

    parser = argparse.ArgumentParser(
        description="Add simulated lifts to a dataset folder's object files (again where made with another width margin)."
    )
    parser.add_argument("folder")
    parser.add_argument("--pairs", type=int, default=24)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument(
        "--mesh-dir", default=None, help="the mesh folder a `cell dataset --mesh-dir` folder was made from"
    )
    args = parser.parse_args(argv)
    try:
        added = add_outcomes(args.folder, args.pairs, args.workers, mesh_dir=args.mesh_dir)
    except DatasetGenerationError as error:
        raise SystemExit(f"error: {error}") from None
    print(f"{added} files gained simulated lifts")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
