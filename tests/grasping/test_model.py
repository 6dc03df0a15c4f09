"""BiGraspFormer's shapes, frames and building blocks."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from grasping.grasp import control_point_distance, poses_to_control_points
from grasping.model import PRESETS, ModelConfig, build_model, count_parameters, to_metric
from grasping.model.grasp_geometry import (
    control_points,
    matrix_to_rotation_6d,
    pairwise_control_point_distance,
    rotation_6d_to_matrix,
)
from grasping.model.heads import GRASP_PARAMETERS
from grasping.model.pointnet2 import ball_query, farthest_point_sample
from robots import robotiq_2f140 as gripper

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
    pointers=True,
)


def _random_rotations(n: int, rng: np.random.Generator) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(n, 3, 3)))
    return q * np.sign(np.linalg.det(q))[:, None, None]


def _check_outputs(out: dict[str, torch.Tensor], B: int, K: int, M: int) -> None:
    assert out["single_translation"].shape == (B, K, 3)
    assert out["single_rotation"].shape == (B, K, 3, 3)
    assert out["single_width"].shape == (B, K)
    assert out["pair_translation"].shape == (B, M, 2, 3)
    assert out["pair_rotation"].shape == (B, M, 2, 3, 3)
    assert out["pair_width"].shape == (B, M, 2)
    assert out["pair_quality"].shape == (B, M)
    for R in (out["single_rotation"], out["pair_rotation"]):
        eye = torch.eye(3).expand_as(R)
        assert torch.allclose(R.transpose(-1, -2) @ R, eye, atol=1e-5)
        assert torch.allclose(torch.linalg.det(R), torch.ones(R.shape[:-2]), atol=1e-5)
    for w in (out["single_width"], out["pair_width"]):
        assert (w >= 0).all() and (w <= gripper.MAX_OPENING).all()
    assert (out["pair_quality"] >= 0).all() and (out["pair_quality"] <= 1).all()


def test_small_detr_preset_shapes_and_frames():
    config = PRESETS["small_detr"]
    model = build_model("small_detr").eval()
    x = torch.rand(2, config.n_points, 3) * 2 - 1
    with torch.no_grad():
        out = model(x)
    _check_outputs(out, 2, config.single_queries, config.bimanual_queries)


def test_paper_preset_sizes_and_structure():
    paper = PRESETS["paper"]
    assert (paper.n_points, paper.n_centres, paper.width) == (2048, 512, 512)
    assert (paper.single_queries, paper.bimanual_queries) == (512, 512)
    assert (paper.encoder_blocks, paper.sgp_blocks, paper.bgg_blocks) == (6, 6, 6)
    model = build_model("paper")
    assert len(model.encoder.blocks) == 6 and len(model.proposer.blocks) == 6 and len(model.generator.blocks) == 6
    assert len([m for m in model.proposer.head.modules() if isinstance(m, torch.nn.Linear)]) == 3
    assert len([m for m in model.generator.head.modules() if isinstance(m, torch.nn.Linear)]) == 7
    assert 40e6 < count_parameters(model) < 90e6
    # One forward of the paper's structure (2048 points, 512 centres, 512 + 512 queries,
    # 6/6/6 blocks) at a reduced width, to keep the test fast on two cores.
    reduced = build_model(paper.with_changes(width=32, heads=2, ffn=32, sa_mlp1=(16, 16), sa_mlp2=(16, 32))).eval()
    with torch.no_grad():
        out = reduced(torch.rand(1, 2048, 3) * 2 - 1)
    _check_outputs(out, 1, 512, 512)


def test_batched_equals_unbatched():
    torch.manual_seed(0)
    model = build_model(TINY).eval()
    x = torch.rand(3, TINY.n_points, 3) * 2 - 1
    with torch.no_grad():
        batched = model(x)
        single = model(x[1:2])
    for key in batched:
        assert torch.allclose(batched[key][1:2], single[key], atol=1e-5), key


def test_to_metric_scales_translations_only():
    model = build_model(TINY).eval()
    with torch.no_grad():
        out = model(torch.rand(2, TINY.n_points, 3))
    metric = to_metric(out, torch.tensor([2.0, 0.5]))
    assert torch.allclose(metric["single_translation"][0], 2.0 * out["single_translation"][0])
    assert torch.allclose(metric["pair_translation"][1], 0.5 * out["pair_translation"][1])
    assert torch.equal(metric["single_width"], out["single_width"])


def test_farthest_point_sample_is_greedy_and_prefix_consistent():
    rng = np.random.default_rng(0)
    xyz = torch.as_tensor(rng.uniform(-1, 1, (2, 200, 3)), dtype=torch.float32)
    idx = farthest_point_sample(xyz, 40)
    for b in range(2):
        p = xyz[b].numpy()
        chosen = [int(idx[b, 0])]
        for _ in range(39):
            d = np.min(((p[:, None] - p[chosen][None]) ** 2).sum(-1), axis=1)
            chosen.append(int(d.argmax()))
        assert chosen == idx[b].tolist()
    # the numpy path used for single clouds gives the same ordering
    assert torch.equal(farthest_point_sample(xyz[1:2], 40), idx[1:2])
    assert torch.equal(farthest_point_sample(xyz, 10), idx[:, :10])


def test_ball_query_returns_points_inside_the_ball():
    rng = np.random.default_rng(1)
    xyz = torch.as_tensor(rng.uniform(-1, 1, (1, 300, 3)), dtype=torch.float32)
    centres = xyz[:, :20]
    idx = ball_query(xyz, centres, 0.3, 8)
    d = (xyz[0][idx[0]] - centres[0][:, None]).norm(dim=-1)
    assert (d <= 0.3 + 1e-6).all()
    inside = (torch.cdist(centres[0], xyz[0]) <= 0.3).sum(-1)
    distinct = torch.tensor([len(set(row.tolist())) for row in idx[0]])
    assert torch.equal(distinct, inside.clamp(max=8))


def test_rotation_6d_round_trip_and_control_points_match_numpy():
    rng = np.random.default_rng(2)
    R = torch.as_tensor(_random_rotations(10, rng))
    assert torch.allclose(rotation_6d_to_matrix(matrix_to_rotation_6d(R)), R, atol=1e-10)
    t = torch.as_tensor(rng.normal(size=(10, 3)))
    w = torch.as_tensor(rng.uniform(0, 0.14, 10))
    T = np.tile(np.eye(4), (10, 1, 1))
    T[:, :3, :3] = R.numpy()
    T[:, :3, 3] = t.numpy()
    expected = poses_to_control_points(T, w.numpy())
    assert np.allclose(control_points(R, t, w).numpy(), expected, atol=1e-12)
    d = pairwise_control_point_distance(torch.as_tensor(expected[:4]), torch.as_tensor(expected))
    assert np.allclose(d.numpy(), control_point_distance(expected[:4, None], expected[None]), atol=1e-12)


@pytest.mark.parametrize("preset", sorted(PRESETS))
def test_preset_config_round_trip(preset):
    config = PRESETS[preset]
    assert ModelConfig.from_dict(config.to_dict()) == config


def test_eval_set_abstraction_with_folded_batch_norm_equals_the_training_path():
    torch.manual_seed(3)
    model = build_model(TINY)
    with torch.no_grad():
        model.train()
        for _ in range(3):  # non-trivial running statistics
            model(torch.rand(4, TINY.n_points, 3) * 2 - 1)
        model.eval()
        sa = model.encoder.pointnet.sa2
        grouped = torch.rand(2, 10, 8, 3 + model.encoder.pointnet.sa1.out_features)
        reference = sa.mlp(grouped.permute(0, 3, 1, 2)).permute(0, 2, 3, 1)  # eval-mode conv + BN
        assert torch.allclose(sa._folded_mlp(grouped), reference, atol=1e-5)


def _zero_translation_correction(head_linear: torch.nn.Linear, grasps: int) -> None:
    """Zero the rows of a head's last layer that give each grasp's translation correction."""
    with torch.no_grad():
        for g in range(grasps):
            rows = slice(GRASP_PARAMETERS * g, GRASP_PARAMETERS * g + 3)
            head_linear.weight[rows] = 0.0
            head_linear.bias[rows] = 0.0


def test_pointers_put_the_pads_on_the_object_at_any_scale():
    model = build_model(TINY).eval()
    assert TINY.pointers
    _zero_translation_correction(model.proposer.head.mlp.last, 1)
    _zero_translation_correction(model.generator.head.mlp.last, 2)
    cloud = torch.rand(1, TINY.n_points, 3) * torch.tensor([1.0, 0.4, 0.2]) - 0.3
    lo, hi = cloud[0].min(0).values, cloud[0].max(0).values
    with torch.no_grad():
        outputs = [model(cloud, torch.tensor([s])) for s in (0.5, 2.0)]
    for out, s in zip(outputs, (0.5, 2.0)):
        for prefix in ("single", "pair"):
            R, t = out[f"{prefix}_rotation"], out[f"{prefix}_translation"]
            pads = t + R[..., :, 2] * (gripper.GRASP_DEPTH / s)  # the pad centre, normalised units
            assert (pads >= lo - 1e-5).all() and (pads <= hi + 1e-5).all()
    # the scale moves the origin along the approach only; orientation does not change
    assert torch.allclose(outputs[0]["pair_rotation"], outputs[1]["pair_rotation"])
    assert not torch.allclose(outputs[0]["pair_translation"], outputs[1]["pair_translation"])


def test_bimanual_grasps_start_from_the_single_proposals():
    # One single proposal and no corrections: every bimanual grasp is that proposal.
    model = build_model(TINY.with_changes(single_queries=1)).eval()
    with torch.no_grad():
        model.generator.head.mlp.last.weight[: 2 * GRASP_PARAMETERS] = 0.0
        model.generator.head.mlp.last.bias[: 2 * GRASP_PARAMETERS] = 0.0
        out = model(torch.rand(2, TINY.n_points, 3) - 0.5, torch.tensor([0.4, 0.7]))
    M = TINY.bimanual_queries
    for key in ("translation", "rotation", "width"):
        single = out[f"single_{key}"][:, :, None].expand_as(out[f"pair_{key}"])
        assert torch.allclose(out[f"pair_{key}"], single, atol=1e-5), key
    assert out["pair_translation"].shape == (2, M, 2, 3)


def test_without_pointers_the_heads_are_the_papers_plain_regression():
    model = build_model(TINY.with_changes(pointers=False))
    assert model.proposer.pointer is None and model.generator.pointer is None
    with torch.no_grad():
        _check_outputs(model.eval()(torch.rand(2, TINY.n_points, 3)), 2, TINY.single_queries, TINY.bimanual_queries)
    # checkpoints written before the pointers existed load as the plain heads
    assert not ModelConfig.from_dict({k: v for k, v in TINY.to_dict().items() if k != "pointers"}).pointers
