"""Reading a `cell dataset` folder into `TrainingObject`s (world frame, as the camera sees it)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from grasping.dataset import DatasetIndex, ObjectRecord, read_object_file
from grasping.errors import DatasetError
from grasping.train.training_object import TrainingObject


def record_to_training_object(record: ObjectRecord, name: str) -> TrainingObject:
    """Move the object-frame labels into the world frame of the record's cloud.

    Needs our own files' extras (cloud, mesh, single grasps, pose): DA2's files have no
    observed cloud, so they raise `DatasetError`.
    """
    required = {
        "cloud/points": record.cloud_points,
        "object/vertices": record.vertices,
        "object/faces": record.faces,
        "object/com": record.com,
        "object/T_world_object": record.T_world_object,
        "single/poses": record.grasp_poses,
        "single/widths": record.grasp_widths,
    }
    missing = [key for key, value in required.items() if value is None]
    if missing:
        raise DatasetError(f"object {name!r} lacks {missing}, needed for training (make data with `cell dataset`)")
    T_world_object = np.asarray(record.T_world_object, dtype=np.float64)
    if record.pair_widths is not None:
        pair_widths = np.asarray(record.pair_widths, dtype=np.float64).reshape(-1, 2)
    elif record.pair_indices is not None:
        pair_widths = np.asarray(record.grasp_widths, dtype=np.float64)[np.asarray(record.pair_indices)]
    else:
        raise DatasetError(f"object {name!r} has neither grasps/widths nor grasps/indices for its pairs")
    return TrainingObject(
        name=name,
        cloud=np.asarray(record.cloud_points, dtype=np.float64),
        single_poses=T_world_object @ np.asarray(record.grasp_poses, dtype=np.float64),
        single_widths=np.asarray(record.grasp_widths, dtype=np.float64),
        pair_poses=T_world_object @ np.asarray(record.pair_transforms, dtype=np.float64),
        pair_widths=pair_widths,
        pair_quality=np.clip(np.asarray(record.quality, dtype=np.float64), 0.0, 1.0),
        mesh_vertices=np.asarray(record.vertices, dtype=np.float64),
        mesh_faces=np.asarray(record.faces, dtype=np.int64),
        com=np.asarray(record.com, dtype=np.float64).reshape(3),
        T_world_object=T_world_object,
        cloud_camera=None if record.cloud_camera is None else np.asarray(record.cloud_camera, dtype=np.int64),
        dense_index=None if record.dense is None else record.dense.point_index,
        dense_labels=None if record.dense is None else record.dense.labels,
        dense_pairs=None if record.dense is None else record.dense.pairs,
        dense_outcomes=None if record.dense is None else record.dense.outcomes,
    )


def compact_for_dense_training(obj: TrainingObject) -> TrainingObject:
    """The object without what the anchored heads never read (the sparse grasp and pair
    labels) and with its pair table in compact types: thousands of objects fit in memory."""
    pairs = obj.dense_pairs
    compact_pairs = pairs._replace(
        i=pairs.i.astype(np.int32), j=pairs.j.astype(np.int32),
        force_closure=pairs.force_closure.astype(np.float32), dexterity=pairs.dexterity.astype(np.float32),
        torque=pairs.torque.astype(np.float32), quality=pairs.quality.astype(np.float32),
    )  # fmt: skip
    return replace(
        obj,
        single_poses=np.zeros((0, 4, 4)), single_widths=np.zeros(0),
        pair_poses=np.zeros((0, 2, 4, 4)), pair_widths=np.zeros((0, 2)), pair_quality=np.zeros(0),
        cloud=obj.cloud.astype(np.float32), dense_pairs=compact_pairs,
    )  # fmt: skip


def load_training_objects(
    roots: str | Path | list[str | Path], split: str, progress: bool = False, dense: bool = False
) -> list[TrainingObject]:
    """Every object of `split` in one or several dataset folders, skipping those without
    labels (with `dense`: without dense labels or without a graspable labelled point).

    Objects are named `<folder name>/<file stem>`, so folders may share file names.
    """
    roots = [roots] if isinstance(roots, (str, Path)) else list(roots)
    files = [path for root in roots for path in DatasetIndex(root).files(split)]
    objects = []
    for path in tqdm(files, desc=f"reading {split}", disable=not progress, leave=False):
        obj = record_to_training_object(read_object_file(path), f"{path.parent.name}/{path.stem}")
        if len(obj.cloud) < 64:
            continue
        if dense and (obj.dense_labels is None or not obj.dense_labels.graspable.any()):
            continue
        if dense:
            obj = compact_for_dense_training(obj)
        if not dense and not len(obj.single_poses):
            continue
        objects.append(obj)
    return objects
