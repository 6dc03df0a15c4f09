"""A small synthetic object with hand-made grasp labels, for the model's tests.

A standing board (0.5 x 0.04 x 0.3 m) whose top edge is pinched from above across its
thickness: every label is an exact antipodal grasp, made here without the analytic
sampler so the model tests do not depend on it.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import trimesh

from grasping.dense_labels import label_points, sample_label_pairs
from grasping.gripper_collision import ObjectCollisionModel
from grasping.train.training_object import TrainingObject
from robots import robotiq_2f140 as gripper
from spatial import pose, yaw_rotation

SIZE = np.array([0.5, 0.04, 0.3])


def top_edge_grasps(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(n, 4, 4) T_object_grasp pinching the top edge across y, and widths (n,)."""
    R = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # x closing = +y, z approach = -z
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, :3, :3] = R
    xs = np.linspace(-0.22, 0.22, n)
    centres = np.stack([xs, np.zeros(n), np.full(n, SIZE[2] - 0.02)], -1)
    poses[:, :3, 3] = centres - gripper.GRASP_DEPTH * R[:, 2]
    return poses, np.full(n, 0.08)


def board_object(seed: int = 0, n_grasps: int = 24, yaw: float | None = None) -> TrainingObject:
    rng = np.random.default_rng(seed)
    mesh = trimesh.creation.box(SIZE)
    mesh.apply_translation([0, 0, SIZE[2] / 2])
    yaw = rng.uniform(-np.pi, np.pi) if yaw is None else yaw
    T_world_object = pose(yaw_rotation(yaw), [*rng.uniform(-0.1, 0.1, 2), 0.0])
    points, faces = trimesh.sample.sample_surface(mesh, 3000, seed=seed)
    points = points[mesh.face_normals[faces][:, 2] > -0.5]  # the table hides the bottom
    cloud = points @ T_world_object[:3, :3].T + T_world_object[:3, 3] + rng.normal(0, 0.001, points.shape)
    poses, widths = top_edge_grasps(n_grasps)
    i, j = np.triu_indices(n_grasps, 1)
    separation = np.abs(poses[i, 0, 3] - poses[j, 0, 3])
    keep = separation > 0.2
    i, j = i[keep], j[keep]
    quality = np.clip(separation[keep] / 0.44, 0.0, 1.0)
    world_poses = T_world_object @ poses
    return TrainingObject(
        name=f"board_{seed}",
        cloud=cloud,
        single_poses=world_poses,
        single_widths=widths,
        pair_poses=np.stack([world_poses[i], world_poses[j]], axis=1),
        pair_widths=np.stack([widths[i], widths[j]], axis=1),
        pair_quality=quality,
        mesh_vertices=np.asarray(mesh.vertices),
        mesh_faces=np.asarray(mesh.faces),
        com=np.array([0.0, 0.0, SIZE[2] / 2]),
        T_world_object=T_world_object,
    )


def dense_board_object(seed: int = 0, n_labelled: int = 600, yaw: float | None = None) -> TrainingObject:
    """The board with dense labels (`grasping.dense_labels`) on `n_labelled` of its cloud
    points and DA2-scored pairs of them, as `cell dataset` writes them."""

    obj = board_object(seed, yaw=yaw)
    rng = np.random.default_rng(seed + 100)
    index = np.sort(rng.choice(len(obj.cloud), size=min(n_labelled, len(obj.cloud)), replace=False))
    T = obj.T_world_object
    points_object = (obj.cloud[index] - T[:3, 3]) @ T[:3, :3]
    mesh = trimesh.Trimesh(obj.mesh_vertices, obj.mesh_faces, process=False)
    labels = label_points(ObjectCollisionModel(mesh), points_object)
    gravity = T[:3, :3].T @ np.array([0.0, 0.0, -1.0])
    pairs = sample_label_pairs(labels, obj.com, gravity, 0.35, 8, rng)
    return replace(obj, dense_index=index, dense_labels=labels, dense_pairs=pairs)
