"""Inference wrapper: input checks, frames (translation exact, rotation consistent), CLI."""

from __future__ import annotations

import json

import numpy as np
import open3d as o3d
import pytest
import torch
from torch import nn

import grasping
from cell.cli import main
from grasping.errors import CheckpointError, GraspingError, InvalidCloudError
from grasping.model import ModelConfig, build_model
from grasping.model.checkpoint import save_checkpoint
from grasping.predictor import GraspPredictor, canonical_yaw, default_checkpoint_path, load_model
from spatial import yaw_rotation
from tests.grasping.synthetic_board import board_object

TINY = ModelConfig(
    n_points=256,
    n_centres=32,
    sa_samples=(8, 8),
    sa_mlp1=(16, 16),
    sa_mlp2=(32, 32),
    width=32,
    heads=2,
    ffn=64,
    encoder_blocks=1,
    sgp_blocks=1,
    bgg_blocks=1,
    single_queries=16,
    bimanual_queries=12,
)


_yaw = yaw_rotation


@pytest.fixture(scope="module")
def predictor() -> GraspPredictor:
    torch.manual_seed(0)
    return GraspPredictor(build_model(TINY))


@pytest.fixture(scope="module")
def cloud() -> np.ndarray:
    return board_object(0).cloud


@pytest.mark.parametrize(
    "points, message",
    [
        (np.zeros((0, 3)), "empty"),
        (np.full((500, 3), np.nan), "NaN"),
        (np.random.default_rng(0).uniform(0, 0.5, (20, 3)), "at least 64"),
        (np.random.default_rng(0).uniform(0, 0.05, (500, 3)), "largest extent"),
        (np.random.default_rng(0).uniform(0, 5.0, (500, 3)), "largest extent"),
        (np.random.default_rng(0).uniform(0, 500.0, (500, 3)), "metres"),
        (np.zeros((100, 2)), r"shape \(N, 3\)"),
        ("not a cloud", "numeric"),
    ],
)
def test_bad_clouds_raise(predictor, points, message):
    with pytest.raises(InvalidCloudError, match=message):
        predictor.predict(points)


def test_predictions_are_ranked_valid_grasps(predictor, cloud):
    pairs = predictor.predict(cloud)
    assert len(pairs) == TINY.bimanual_queries
    qualities = [p.quality for p in pairs]
    assert qualities == sorted(qualities, reverse=True)
    assert all(0.0 <= q <= 1.0 for q in qualities)
    assert len(predictor.predict(cloud, top_k=3)) == 3
    assert [p.quality for p in predictor.predict(cloud, top_k=3)] == qualities[:3]
    with pytest.raises(InvalidCloudError, match="top_k"):
        predictor.predict(cloud, top_k=0)


def test_same_cloud_gives_the_same_grasps(predictor, cloud):
    a, b = predictor.predict_arrays(cloud), predictor.predict_arrays(cloud)
    assert np.array_equal(a.pair_poses, b.pair_poses)


def test_translation_is_handled_exactly(predictor, cloud):
    # The wrapper subtracts the centroid (in float64) before the network sees the cloud,
    # so a shifted cloud gives the same network input up to float32 rounding of ~1e-7
    # relative; grasps must move with the shift to well under a millimetre.
    shift = np.array([0.31, -0.22, 0.05])
    a = predictor.predict_arrays(cloud)
    b = predictor.predict_arrays(cloud + shift)
    assert np.allclose(b.pair_poses[..., :3, 3], a.pair_poses[..., :3, 3] + shift, atol=1e-5)
    assert np.allclose(b.pair_poses[..., :3, :3], a.pair_poses[..., :3, :3], atol=1e-5)
    assert np.allclose(b.quality, a.quality, atol=1e-6)
    assert np.allclose(b.single_poses[:, :3, 3], a.single_poses[:, :3, 3] + shift, atol=1e-5)


class _FarthestPointGrasper(nn.Module):
    """A network that is exactly yaw-equivariant by construction: every grasp sits on the
    input point farthest from the centroid, approaching from above, closing across the
    horizontal direction to it. It checks the wrapper's frame handling, not learning."""

    def __init__(self, config: ModelConfig):
        super().__init__()
        self.config = config

    def forward(self, points: torch.Tensor, scale: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        B, K, M = points.shape[0], 4, 3
        far = points[torch.arange(B), (points**2).sum(-1).argmax(-1)]  # (B, 3)
        x = torch.nn.functional.normalize(torch.stack([-far[:, 1], far[:, 0], torch.zeros(B)], -1), dim=-1)
        z = torch.tensor([0.0, 0.0, -1.0]).expand(B, 3)
        R = torch.stack([x, torch.cross(z, x, dim=-1), z], dim=-1)  # columns x, y, z
        return {
            "single_translation": far[:, None].expand(B, K, 3),
            "single_rotation": R[:, None].expand(B, K, 3, 3),
            "single_width": torch.full((B, K), 0.05),
            "pair_translation": far[:, None, None].expand(B, M, 2, 3),
            "pair_rotation": R[:, None, None].expand(B, M, 2, 3, 3),
            "pair_width": torch.full((B, M, 2), 0.05),
            "pair_quality": torch.linspace(0.2, 0.8, M).expand(B, M),
        }


def test_rotated_and_translated_cloud_moves_the_grasps_with_it(cloud):
    predictor = GraspPredictor(_FarthestPointGrasper(TINY))  # type: ignore[arg-type]
    R, t = _yaw(0.9), np.array([0.2, -0.1, 0.0])
    a = predictor.predict(cloud)
    b = predictor.predict(cloud @ R.T + t)
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    for pa, pb in zip(a, b):
        expected = pa.transformed(T)
        assert np.allclose(pb.first.pose, expected.first.pose, atol=1e-5)
        assert np.allclose(pb.second.pose, expected.second.pose, atol=1e-5)
        assert pb.quality == pytest.approx(pa.quality)
    # and the grasp sits exactly on a cloud point (metres, caller's frame), one of the
    # farthest from the centroid (the subsample may miss the very farthest)
    position = a[0].first.position
    assert np.linalg.norm(cloud - position, axis=1).min() < 1e-6
    radii = np.linalg.norm(cloud - cloud.mean(0), axis=1)
    assert np.linalg.norm(position - cloud.mean(0)) > 0.95 * radii.max()


def _assert_moved_with(a, b, T: np.ndarray, atol: float) -> None:
    """Pairs `b` (predicted on the cloud moved by T) equal pairs `a` moved by T."""
    assert np.allclose(b.pair_poses, T @ a.pair_poses, atol=atol)
    assert np.allclose(b.quality, a.quality, atol=1e-6)
    assert np.allclose(b.single_poses, T @ a.single_poses, atol=atol)


def _yawed(cloud: np.ndarray, angle: float, pivot: np.ndarray, shift: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    T = np.eye(4)
    T[:3, :3] = _yaw(angle)
    T[:3, 3] = pivot - _yaw(angle) @ pivot + shift
    return cloud @ T[:3, :3].T + T[:3, 3], T


def test_learned_network_turns_with_the_cloud_through_the_canonical_yaw(predictor, cloud):
    """The network itself is not rotation-equivariant; the wrapper turns every cloud to its
    canonical yaw (principal horizontal axis) first. The same subsample indices are drawn
    for the turned cloud, so the network sees the same canonical input up to float32
    rounding (~1e-7 relative) and the grasps must turn with the cloud to within 0.1 mm
    (1e-4 m), for any weights."""
    a = predictor.predict_arrays(cloud)
    for angle in (0.7, np.pi / 2, -2.5):
        moved, T = _yawed(cloud, angle, np.array([0.1, -0.2, 0.0]), np.array([0.25, 0.1, 0.0]))
        _assert_moved_with(a, predictor.predict_arrays(moved), T, atol=1e-4)
    # Without the canonical yaw the same network does not follow the turn: the check has teeth.
    plain = GraspPredictor(predictor.model, use_canonical_yaw=False)
    moved, T = _yawed(cloud, np.pi / 2, cloud.mean(0), np.zeros(3))
    a, b = plain.predict_arrays(cloud), plain.predict_arrays(moved)
    assert np.abs(b.pair_poses[..., :3, 3] - (T @ a.pair_poses)[..., :3, 3]).max() > 1e-2


def test_views_pool_the_predictions_on_turned_copies_of_the_cloud(cloud):
    torch.manual_seed(0)
    model = build_model(TINY)
    pooled = GraspPredictor(model, views=3, use_canonical_yaw=False).predict_arrays(cloud)
    single_view = GraspPredictor(model, use_canonical_yaw=False)
    M = TINY.bimanual_queries
    assert pooled.pair_poses.shape == (3 * M, 2, 4, 4) and len(pooled.single_poses) == 3 * TINY.single_queries
    assert np.all(np.diff(pooled.quality) <= 0)
    for k in range(3):
        # view k sees the cloud turned by -2 pi k / 3; its grasps come back turned by +2 pi k / 3
        R = _yaw(2 * np.pi * k / 3)
        T = np.eye(4)
        T[:3, :3] = R
        expected = single_view.predict_arrays(cloud @ R)  # rows R^T p
        for pose, quality in zip(T @ expected.pair_poses, expected.quality):
            i = int(np.argmin(np.abs(pooled.quality - quality)))
            assert pooled.quality[i] == pytest.approx(quality, abs=1e-5)
            assert np.allclose(pooled.pair_poses[i], pose, atol=1e-4)
    with pytest.raises(GraspingError, match="views"):
        GraspPredictor(model, views=0)


def test_canonical_yaw_turns_with_the_cloud(cloud):
    centred = cloud - cloud.mean(0)
    for angle in (0.3, 2.0, -1.2):
        turned = centred @ _yaw(angle).T
        difference = canonical_yaw(turned) - canonical_yaw(centred) - angle
        assert np.isclose(np.angle(np.exp(1j * difference)), 0.0, atol=1e-9)


def test_shipped_checkpoint_turns_and_moves_with_the_cloud(cloud):
    if not default_checkpoint_path().is_file():
        pytest.skip("no shipped checkpoint")
    predictor = load_model()
    moved, T = _yawed(cloud, 2.2, np.array([0.0, 0.3, 0.0]), np.array([-0.2, 0.15, 0.0]))
    _assert_moved_with(predictor.predict_arrays(cloud), predictor.predict_arrays(moved), T, atol=1e-4)


def test_load_model_by_path_and_default(tmp_path, cloud):
    save_checkpoint(tmp_path / "tiny.pt", build_model(TINY), "tiny")
    predictor = load_model(tmp_path / "tiny.pt")
    assert predictor.n_points == TINY.n_points and not predictor.model.training
    assert len(predictor.predict(cloud, top_k=2)) == 2
    with pytest.raises(CheckpointError, match="does not exist"):
        load_model(tmp_path / "missing.pt")
    if default_checkpoint_path().is_file():
        shipped = grasping.load_model()
        assert shipped.checkpoint["preset"] == "small"
        assert default_checkpoint_path().stat().st_size <= 20 * 2**20


def test_cell_grasp_prints_json(tmp_path, cloud, capsys):
    save_checkpoint(tmp_path / "tiny.pt", build_model(TINY), "tiny")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud))
    o3d.io.write_point_cloud(str(tmp_path / "board.ply"), pcd)
    code = main(
        [
            "grasp",
            "--cloud",
            str(tmp_path / "board.ply"),
            "--json",
            "--top",
            "3",
            "--checkpoint",
            str(tmp_path / "tiny.pt"),
        ]
    )
    assert code == 0
    result = json.loads(capsys.readouterr().out)
    assert len(result["pairs"]) == 3 and result["n_points"] == len(cloud)
    assert np.asarray(result["pairs"][0]["first"]["pose"]).shape == (4, 4)
    assert main(["grasp", "--cloud", str(tmp_path / "nothing.ply"), "--checkpoint", str(tmp_path / "tiny.pt")]) == 2
