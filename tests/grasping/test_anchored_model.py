"""The anchored BiGraspFormer: shapes, the grasp each anchor decodes to, symmetric pair scores."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from grasping.model import AnchoredBiGraspFormer, build_model, get_preset, to_metric
from grasping.model.anchored import decode_anchored
from grasping.sampler import DEFAULT_CLEARANCE
from robots import robotiq_2f140 as gripper
from tests.grasping.tiny_models import TINY_ANCHORED

TINY = TINY_ANCHORED


@pytest.fixture(scope="module")
def model() -> AnchoredBiGraspFormer:
    torch.manual_seed(0)
    return build_model(TINY).eval()


def _clouds(B: int, N: int = 256, seed: int = 0) -> torch.Tensor:
    x = torch.randn(B, N, 3, generator=torch.Generator().manual_seed(seed))
    return x / x.norm(dim=-1).amax(dim=1, keepdim=True)[..., None]


def test_the_presets_build_their_heads():
    assert isinstance(build_model("small"), AnchoredBiGraspFormer)
    assert get_preset("paper").head == "detr" and not get_preset("paper").pointers  # the paper as published
    assert get_preset("small_detr").pointers


def test_every_anchor_gives_one_grasp(model):
    out = model(_clouds(2), torch.full((2,), 0.4))
    A = 2 * TINY.n_centres
    assert out["anchor_index"].shape == (2, A)
    assert out["single_rotation"].shape == (2, A, 3, 3) and out["single_score"].shape == (2, A)
    R = out["single_rotation"]
    eye = torch.eye(3).expand_as(R)
    torch.testing.assert_close(R.transpose(-1, -2) @ R, eye, atol=1e-5, rtol=0)
    assert torch.all(torch.linalg.det(R) > 0.99)
    assert torch.all((out["single_width"] >= 0) & (out["single_width"] <= gripper.MAX_OPENING))


def test_batched_equals_unbatched(model):
    x = _clouds(3, seed=1)
    scale = torch.tensor([0.3, 0.5, 0.7])
    i = torch.randint(0, 2 * TINY.n_centres, (3, 20), generator=torch.Generator().manual_seed(2))
    j = torch.randint(0, 2 * TINY.n_centres, (3, 20), generator=torch.Generator().manual_seed(3))
    batched = model(x, scale, pair_i=i, pair_j=j)
    for b in range(3):
        single = model(x[b : b + 1], scale[b : b + 1], pair_i=i[b : b + 1], pair_j=j[b : b + 1])
        for key in ("single_translation", "single_score", "pair_logits"):
            torch.testing.assert_close(batched[key][b], single[key][0], atol=2e-5, rtol=1e-4)


def test_pair_scores_do_not_depend_on_the_order_of_the_two(model):
    out = model(_clouds(1, seed=4), torch.full((1,), 0.5))
    i = torch.arange(0, 30)[None]
    j = torch.arange(30, 60)[None]
    ij = model.pair_logits(out, i, j, torch.full((1,), 0.5))
    assert ij.shape == (1, 30, 2)  # DA2 quality and lift
    torch.testing.assert_close(ij, model.pair_logits(out, j, i, torch.full((1,), 0.5)))


def test_the_anchor_is_where_the_left_pad_touches():
    """With a zero offset the contact is the anchor, and it lies on the grasp's closing
    axis through the pad centres, the labels' clearance in from the left pad."""
    torch.manual_seed(5)
    raw = torch.randn(1, 40, 11)
    raw[..., 1:4] = 0.0  # no offset
    anchors = torch.rand(1, 40, 3) - 0.5
    scale = torch.full((1,), 0.6)
    grasps = to_metric({f"single_{k}": v for k, v in decode_anchored(raw, anchors, scale).items()}, scale)
    torch.testing.assert_close(grasps["single_contact"], anchors * 0.6)
    x, z = grasps["single_rotation"][..., 0], grasps["single_rotation"][..., 2]
    pad_centres = grasps["single_translation"] + gripper.GRASP_DEPTH * z
    reach = (grasps["single_width"] - 2 * DEFAULT_CLEARANCE).clamp(min=0)[..., None]
    torch.testing.assert_close(pad_centres - 0.5 * reach * x, grasps["single_contact"], atol=1e-6, rtol=0)


def test_precomputed_order_is_the_network_s_own(model):
    x = _clouds(1, seed=6)
    out = model(x, torch.full((1,), 0.5))
    again = model(x, torch.full((1,), 0.5), order=out["anchor_index"])
    torch.testing.assert_close(out["single_translation"], again["single_translation"])


def test_offsets_stay_within_the_sensor_noise(model):
    with torch.no_grad():
        out = to_metric(model(_clouds(1, seed=7), torch.full((1,), 0.5)), torch.full((1,), 0.5))
    anchors = torch.gather(_clouds(1, seed=7), 1, out["anchor_index"][..., None].expand(-1, -1, 3)) * 0.5
    offset = (out["single_contact"] - anchors).norm(dim=-1)
    assert float(offset.max()) <= np.sqrt(3) * 0.01 + 1e-6
