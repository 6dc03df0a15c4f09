"""PointNet++ set abstraction in plain PyTorch (Qi et al. 2017), CPU friendly.

No custom CUDA ops: farthest point sampling is a loop over the centres with batched
tensor work inside, the ball query a masked sort. Both layers share one farthest-point
ordering: the first k points of a greedy FPS ordering are exactly the FPS of k points
from the same start, and they are a subset of the first layer's centres, so the second
layer's centres cost nothing extra.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from torch import nn


def farthest_point_sample(xyz: torch.Tensor, n_samples: int) -> torch.Tensor:
    """Greedy farthest point sampling.

    Starts from the point farthest from the centroid, which makes the result a function
    of the cloud alone (no random start), so an inference is deterministic.

    Args:
        xyz: (B, N, 3) points.
        n_samples: S <= N.
    Returns:
        (B, S) long indices into N, in greedy order.
    """
    B, N, _ = xyz.shape
    if xyz.device.type == "cpu" and B == 1:
        return torch.from_numpy(farthest_point_sample_numpy(xyz[0].detach().numpy(), n_samples))[None]
    batch = torch.arange(B, device=xyz.device)
    indices = torch.empty(B, n_samples, dtype=torch.long, device=xyz.device)
    centroid = xyz.mean(dim=1, keepdim=True)  # (B, 1, 3)
    farthest = ((xyz - centroid) ** 2).sum(-1).argmax(-1)  # (B,)
    min_sq_dist = torch.full((B, N), float("inf"), dtype=xyz.dtype, device=xyz.device)
    for i in range(n_samples):
        indices[:, i] = farthest
        centre = xyz[batch, farthest].unsqueeze(1)  # (B, 1, 3)
        min_sq_dist = torch.minimum(min_sq_dist, ((xyz - centre) ** 2).sum(-1))
        farthest = min_sq_dist.argmax(-1)
    return indices


def farthest_point_sample_numpy(xyz: np.ndarray, n_samples: int, first: np.ndarray | None = None) -> np.ndarray:
    """The same greedy ordering for one (N, 3) cloud; numpy's per-op overhead is a few
    times lower than torch's, which matters for the 512-step loop of a single inference
    and for the training data, which computes every sample's order.

    first: indices that open the ordering (then the greedy continuation from them), for
    training samples that must have some points among the centres.
    """
    x, y, z = (np.ascontiguousarray(c, dtype=np.float64) for c in np.asarray(xyz).T)
    indices = np.empty(n_samples, dtype=np.int64)
    min_sq_dist = np.full(len(x), np.inf)
    d = (x - x.mean()) ** 2 + (y - y.mean()) ** 2 + (z - z.mean()) ** 2
    farthest = int(d.argmax())
    dx, dy, dz = np.empty_like(x), np.empty_like(x), np.empty_like(x)
    start = 0
    if first is not None and len(first):
        first = np.unique(np.asarray(first, dtype=np.int64))[:n_samples]
        start = len(first)
        indices[:start] = first
        for k in first:
            np.minimum(min_sq_dist, (x - x[k]) ** 2 + (y - y[k]) ** 2 + (z - z[k]) ** 2, out=min_sq_dist)
        farthest = int(min_sq_dist.argmax())
    for i in range(start, n_samples):
        indices[i] = farthest
        np.subtract(x, x[farthest], out=dx)
        np.subtract(y, y[farthest], out=dy)
        np.subtract(z, z[farthest], out=dz)
        np.multiply(dx, dx, out=dx)
        dx += dy * dy
        dx += dz * dz
        np.minimum(min_sq_dist, dx, out=min_sq_dist)
        farthest = int(min_sq_dist.argmax())
    return indices


def gather_points(values: torch.Tensor, indices: torch.Tensor) -> torch.Tensor:
    """Pick rows of `values` (B, N, D) at `indices` (B, ...) -> (B, ..., D)."""
    B = values.shape[0]
    flat = indices.reshape(B, -1)
    out = torch.gather(values, 1, flat.unsqueeze(-1).expand(-1, -1, values.shape[-1]))
    return out.reshape(*indices.shape, values.shape[-1])


def ball_query(xyz: torch.Tensor, centres: torch.Tensor, radius: float, n_neighbours: int) -> torch.Tensor:
    """Up to `n_neighbours` points within `radius` of each centre (the nearest always counts).

    Balls with fewer points repeat their first neighbour, as in PointNet++. A centre
    drawn from `xyz` always finds itself, so no ball is empty.

    Args:
        xyz: (B, N, 3) points.
        centres: (B, S, 3).
    Returns:
        (B, S, n_neighbours) long indices into N.
    """
    N = xyz.shape[1]
    k = min(n_neighbours, N)
    sq_dist = torch.cdist(centres, xyz).square()  # (B, S, N)
    # The k nearest, then those outside the ball replaced by the nearest one.
    nearest_sq, nearest = torch.topk(sq_dist, k, dim=-1, largest=False, sorted=True)  # (B, S, k)
    outside = nearest_sq > radius * radius
    nearest = torch.where(outside, nearest[..., :1].expand_as(nearest), nearest)
    if k < n_neighbours:
        nearest = torch.cat([nearest, nearest[..., :1].expand(-1, -1, n_neighbours - k)], dim=-1)
    return nearest


def shared_mlp(widths: list[int]) -> nn.Sequential:
    """1x1 convolutions (a per-point MLP) with batch norm and ReLU after every layer."""
    layers: list[nn.Module] = []
    for c_in, c_out in zip(widths[:-1], widths[1:]):
        layers += [nn.Conv2d(c_in, c_out, 1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True)]
    return nn.Sequential(*layers)


class SetAbstraction(nn.Module):
    """One PointNet++ set-abstraction layer: group by ball query, shared MLP, max-pool.

    Each neighbour enters the MLP as its offset from the centre divided by the radius
    (so the layer sees local shape at a unit scale) concatenated with its feature.
    """

    def __init__(self, radius: float, n_neighbours: int, in_features: int, mlp: tuple[int, ...]):
        super().__init__()
        self.radius = radius
        self.n_neighbours = n_neighbours
        self.mlp = shared_mlp([3 + in_features, *mlp])
        self.out_features = mlp[-1]

    def forward(self, xyz: torch.Tensor, features: torch.Tensor | None, centres: torch.Tensor) -> torch.Tensor:
        """Features of the centres.

        Args:
            xyz: (B, N, 3) input points.
            features: (B, N, D) input features or None.
            centres: (B, S, 3) centre positions (a subset of xyz).
        Returns:
            (B, S, C_out) features.
        """
        neighbours = ball_query(xyz, centres, self.radius, self.n_neighbours)  # (B, S, k)
        offsets = (gather_points(xyz, neighbours) - centres.unsqueeze(2)) / self.radius  # (B, S, k, 3)
        grouped = offsets if features is None else torch.cat([offsets, gather_points(features, neighbours)], -1)
        if self.training:
            x = self.mlp(grouped.permute(0, 3, 1, 2))  # (B, C_out, S, k)
            return x.max(dim=-1).values.transpose(1, 2)  # (B, S, C_out)
        return self._folded_mlp(grouped).max(dim=2).values  # (B, S, C_out)

    def _folded_mlp(self, x: torch.Tensor) -> torch.Tensor:
        """The eval-mode MLP with each batch norm folded into its 1x1 convolution, applied
        channels-last: the same function, several times faster on a CPU.

        x (B, S, k, C_in) -> (B, S, k, C_out).
        """
        layers = list(self.mlp)
        for conv, norm in zip(layers[0::3], layers[1::3]):
            gain = norm.weight / torch.sqrt(norm.running_var + norm.eps)  # (C_out,)
            weight = conv.weight[:, :, 0, 0] * gain[:, None]  # (C_out, C_in)
            bias = norm.bias - norm.running_mean * gain
            x = torch.relu(torch.nn.functional.linear(x, weight, bias))
        return x


class EncodedLevels(NamedTuple):
    """Both set-abstraction levels of a batch.

    order: (B, 2N') indices of the first level's centres into the input points (greedy
    FPS order); centres1 (B, 2N', 3) and features1 (B, 2N', C1); centres2 (B, N', 3) =
    centres1[:, :N'] and features2 (B, N', C2).
    """

    order: torch.Tensor
    centres1: torch.Tensor
    features1: torch.Tensor
    centres2: torch.Tensor
    features2: torch.Tensor


class PointNet2Encoder(nn.Module):
    """Two set-abstraction layers: N points -> 2 N' centres -> N' centres with features."""

    def __init__(
        self,
        n_centres: int,
        radii: tuple[float, float],
        samples: tuple[int, int],
        mlp1: tuple[int, ...],
        mlp2: tuple[int, ...],
    ):
        super().__init__()
        self.n_centres = n_centres
        self.sa1 = SetAbstraction(radii[0], samples[0], 0, mlp1)
        self.sa2 = SetAbstraction(radii[1], samples[1], self.sa1.out_features, mlp2)
        self.out_features = self.sa2.out_features

    def forward(self, xyz: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Encode a batch of normalised clouds.

        Args:
            xyz: (B, N, 3).
        Returns:
            centres (B, N', 3) and their features (B, N', C_sa).
        """
        levels = self.levels(xyz)
        return levels.centres2, levels.features2

    def levels(self, xyz: torch.Tensor, order: torch.Tensor | None = None) -> EncodedLevels:
        """Both levels; `order` (B, >= 2N') is a precomputed FPS order of `xyz` (the
        training data computes it once per sample), None computes it here."""
        n_first = min(2 * self.n_centres, xyz.shape[1])
        order = farthest_point_sample(xyz, n_first) if order is None else order[:, :n_first]  # (B, 2N')
        centres1 = gather_points(xyz, order)  # (B, 2N', 3)
        features1 = self.sa1(xyz, None, centres1)  # (B, 2N', C1)
        n_second = min(self.n_centres, n_first)
        centres2 = centres1[:, :n_second]  # FPS prefix (see module docstring)
        features2 = self.sa2(centres1, features1, centres2)  # (B, N', C2)
        return EncodedLevels(order, centres1, features1, centres2, features2)
