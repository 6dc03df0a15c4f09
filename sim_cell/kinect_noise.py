"""Depth error model of the Azure Kinect in NFOV unbinned mode (640 x 576).

From the Azure Kinect DK hardware specification: random error std <= 17 mm, systematic
error < 11 mm + 0.1 % of distance, operating range 0.5-3.86 m; invalid pixels where the
signal is mixed (depth edges, "flying pixels"), out of range, or too weak (grazing
incidence). Errors are applied along each pixel's ray (a time-of-flight camera measures
radial distance), then the depth is rounded to the sensor's 1 mm steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter, minimum_filter


@dataclass(frozen=True)
class KinectNoiseModel:
    """Parameters of the depth error model; lengths in [m].

    random_std_near / random_std_far: std of the random error at `near` / `far` distance;
        between them it grows with the square of the distance (the returned signal falls
        off as 1/d^2, the phase noise grows as its inverse), see `random_std`.
    offset_max, field_max, scale_max: per-capture systematic error: a constant offset, a
        smooth field across the image (`smooth_field`, `field_grid` cosine frequencies),
        and a scale error of up to `scale_max` of the distance. Their sum stays within
        offset_max + field_max + scale_max * d (the defaults: 7 mm + 0.1 % d, inside the
        specification's 11 mm + 0.1 % d).
    edge_relative, edge_absolute: a pixel whose depth differs from a neighbour's by more
        than edge_relative * depth + edge_absolute is a mixed pixel and reads invalid.
    grazing_angle: [rad] beyond this angle between ray and surface normal a pixel reads invalid.
    incidence_gain: random std grows by (1 + incidence_gain * (1 / cos(angle) - 1)).
    quantisation: depth step of the output.
    """

    random_std_near: float = 0.0015
    random_std_far: float = 0.017
    near: float = 0.5
    far: float = 3.86
    offset_max: float = 0.003
    field_max: float = 0.004
    scale_max: float = 0.001
    field_grid: tuple[int, int] = (4, 5)
    edge_relative: float = 0.02
    edge_absolute: float = 0.01
    grazing_angle: float = np.radians(80.0)
    incidence_gain: float = 0.3
    quantisation: float = 0.001

    def random_std(self, distance: np.ndarray) -> np.ndarray:
        """Std [m] of the random depth error at `distance` [m] (radial), facing the camera.

        sigma(d) = a + b d^2 with sigma(near) = random_std_near and sigma(far) = random_std_far:
        1.5 mm at 0.5 m, 2.3 mm at 1 m, 5.5 mm at 2 m, 17 mm at 3.86 m (defaults).
        """
        b = (self.random_std_far - self.random_std_near) / (self.far**2 - self.near**2)
        a = self.random_std_near - b * self.near**2
        return a + b * np.square(distance)  # keeps the dtype of `distance`

    def systematic_bias(self, distance: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """(H, W) systematic error [m] of one capture for the (H, W) radial `distance` image [m]."""
        h, w = distance.shape
        offset = rng.uniform(-self.offset_max, self.offset_max)
        scale = rng.uniform(-self.scale_max, self.scale_max)
        return (offset + self.smooth_field((h, w), rng)).astype(distance.dtype) + scale * distance

    def smooth_field(self, shape: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
        """(H, W) smooth random field [m], |field| <= field_max: low-frequency cosines across the image.

        field(v, u) = sum_ij c_ij cos(pi i v / H) cos(pi j u / W), i < field_grid[0], j < field_grid[1],
        c_ij ~ N(0, 1) / (1 + i + j), rescaled to a peak of field_max * U(0.3, 1).
        """
        h, w = shape
        ni, nj = self.field_grid
        coefficients = rng.standard_normal((ni, nj)) / (1.0 + np.add.outer(np.arange(ni), np.arange(nj)))
        rows = np.cos(np.pi * np.outer(np.arange(h) / h, np.arange(ni)))  # (H, ni)
        cols = np.cos(np.pi * np.outer(np.arange(nj), np.arange(w) / w))  # (nj, W)
        field = np.einsum("ik,kj->ij", (rows @ coefficients).astype(np.float32), cols.astype(np.float32))  # not BLAS: K is tiny
        peak = np.abs(field).max()
        return field * (self.field_max * rng.uniform(0.3, 1.0) / peak) if peak > 0 else field

    def edge_mask(self, depth: np.ndarray, hit: np.ndarray) -> np.ndarray:
        """(H, W) bool: pixels next to a depth discontinuity (or to a pixel with no return)."""
        filled = np.where(hit, depth, np.inf)
        high = maximum_filter(filled, size=3, mode="nearest")
        low = minimum_filter(np.where(hit, depth, 0.0), size=3, mode="nearest")
        missing_neighbour = ~np.isfinite(high)
        jump = np.maximum(high - depth, depth - low)
        return hit & (missing_neighbour | (jump > self.edge_relative * depth + self.edge_absolute))

    def apply(
        self,
        depth: np.ndarray,
        ray_norm: np.ndarray,
        cos_incidence: np.ndarray,
        hit: np.ndarray,
        depth_range: tuple[float, float],
        rng: np.random.Generator,
    ) -> np.ndarray:
        """Noisy (H, W) depth [m] (0 = invalid) from the ideal depth along the optical axis.

        ray_norm: (H, W) length of each pixel's ray direction scaled to unit depth (radial
        distance = depth * ray_norm); cos_incidence: (H, W) |cos| of the ray-normal angle.
        """
        depth, ray_norm = depth.astype(np.float32, copy=False), ray_norm.astype(np.float32, copy=False)
        distance = depth * ray_norm
        cos_incidence = np.clip(cos_incidence.astype(np.float32, copy=False), 1e-3, 1.0)
        std = self.random_std(distance) * (1.0 + self.incidence_gain * (1.0 / cos_incidence - 1.0))
        bias = self.systematic_bias(distance, rng).astype(np.float32, copy=False)
        measured = distance + bias + std * rng.standard_normal(depth.shape, dtype=np.float32)
        noisy = np.round(measured / (ray_norm * self.quantisation)) * np.float32(self.quantisation)
        valid = hit & (noisy >= depth_range[0]) & (noisy <= depth_range[1])
        valid &= cos_incidence > np.cos(self.grazing_angle)
        valid &= ~self.edge_mask(depth, hit)
        return np.where(valid, noisy, 0.0).astype(np.float32)
