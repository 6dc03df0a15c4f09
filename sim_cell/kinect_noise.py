"""Depth error model of the Azure Kinect in NFOV unbinned mode (640 x 576).

From the Azure Kinect DK hardware specification: random error std <= 17 mm, systematic
error < 11 mm + 0.1 % of distance, operating range 0.5-3.86 m; invalid pixels where the
signal is mixed (depth edges, "flying pixels"), out of range, or too weak (grazing
incidence). Errors are applied along each pixel's ray (a time-of-flight camera measures
radial distance), then the depth is rounded to the sensor's 1 mm steps.

Options for the errors a real Kinect has beyond that, all off by default (the training
data is made with the defaults; `KINECT_ERRORS` names settings with them on):

- per-camera depth bias: each device reads distances with its own fixed scale and
  offset error (`camera_scale_std`, `camera_offset_std`; drawn once per camera name and
  `camera_seed`, the same in every capture), which `cell calibrate` measures on its board;
- flying pixels: a fraction of the mixed pixels at depth edges reads a depth between the
  foreground and the background instead of nothing (`flying_pixel_fraction`);
- multipath in concave corners: light bounced off the neighbouring surface lengthens the
  measured path where two faces meet inward (an object standing on the table, the inside
  of a bin): up to `multipath_max` where the depth lies `multipath_depth` behind the
  local average over `multipath_window` pixels (`multipath_gain` scales it).

The Azure Kinect DK datasheet gives a systematic error below 11 mm + 0.1 % of the
distance; published evaluations (Tolgyessy et al. 2021, Kurillo et al. 2022) measure a
few mm of device-specific offset, a scale error of order 0.1 %, mixed pixels at edges and
a multipath error in corners.
"""

from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import maximum_filter, minimum_filter, uniform_filter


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
    camera_scale_std, camera_offset_std, camera_seed: per-camera fixed depth scale error
        (fraction of the distance) and offset [m], N(0, std) drawn from the camera's name
        and `camera_seed` (`camera_bias`); 0: none.
    flying_pixel_fraction: fraction of the mixed edge pixels that read a mix of the
        foreground and background depths instead of invalid; 0: all invalid.
    multipath_max, multipath_depth, multipath_window, multipath_gain: concave-corner
        error (see the module doc); multipath_max 0: none.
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
    camera_scale_std: float = 0.0
    camera_offset_std: float = 0.0
    camera_seed: int = 0
    flying_pixel_fraction: float = 0.0
    multipath_max: float = 0.0
    multipath_depth: float = 0.01
    multipath_window: int = 15
    multipath_gain: float = 1.0

    def camera_bias(self, camera_name: str) -> tuple[float, float]:
        """(scale error [fraction], offset [m]) this model gives the camera `camera_name`, fixed per camera."""
        if self.camera_scale_std == 0.0 and self.camera_offset_std == 0.0:
            return 0.0, 0.0
        rng = np.random.default_rng([self.camera_seed, zlib.crc32(camera_name.encode())])
        return float(rng.normal(0.0, self.camera_scale_std)), float(rng.normal(0.0, self.camera_offset_std))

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
        field = np.einsum(
            "ik,kj->ij", (rows @ coefficients).astype(np.float32), cols.astype(np.float32)
        )  # not BLAS: K is tiny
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

    def multipath_bias(self, depth: np.ndarray, hit: np.ndarray, edges: np.ndarray) -> np.ndarray:
        """(H, W) extra radial distance [m] in concave corners of the ideal (H, W) `depth`.

        Inverse depth is affine across a plane, so its local average over the window
        equals its value there; where faces meet inward the point lies behind its
        surroundings and the average of 1/z is larger. Near depth edges (`edges` grown
        by the window) the neighbourhood is another surface: no multipath there.
        """
        if self.multipath_max <= 0.0:
            return np.zeros_like(depth)
        w = int(self.multipath_window)
        inverse = np.where(hit, 1.0 / np.maximum(depth, 1e-6), 0.0).astype(np.float32)
        weight = uniform_filter(hit.astype(np.float32), size=w, mode="nearest")
        mean_inverse = uniform_filter(inverse, size=w, mode="nearest") / np.maximum(weight, 1e-6)
        behind = np.square(depth) * (mean_inverse - inverse)  # [m] behind the local average
        near_edge = maximum_filter(edges | ~hit, size=w, mode="nearest")
        bias = self.multipath_max * np.clip(self.multipath_gain * behind / self.multipath_depth, 0.0, 1.0)
        return np.where(hit & ~near_edge, bias, 0.0).astype(np.float32)

    def flying_pixels(
        self, depth: np.ndarray, hit: np.ndarray, edges: np.ndarray, rng: np.random.Generator
    ) -> tuple[np.ndarray, np.ndarray]:
        """Mixed readings at depth edges: (H, W) depth [m] with a foreground/background mix
        at the chosen edge pixels, and the (H, W) mask of those pixels (they read valid)."""
        if self.flying_pixel_fraction <= 0.0:
            return depth, np.zeros_like(hit)
        near = minimum_filter(np.where(hit, depth, np.inf), size=3, mode="nearest")
        far = maximum_filter(np.where(hit, depth, 0.0), size=3, mode="nearest")
        chosen = edges & np.isfinite(near) & (rng.random(depth.shape) < self.flying_pixel_fraction)
        mix = rng.random(depth.shape).astype(np.float32)
        mixed = np.where(chosen, mix * near + (1.0 - mix) * far, depth).astype(np.float32)
        return mixed, chosen

    def apply(
        self,
        depth: np.ndarray,
        ray_norm: np.ndarray,
        cos_incidence: np.ndarray,
        hit: np.ndarray,
        depth_range: tuple[float, float],
        rng: np.random.Generator,
        camera_name: str = "",
    ) -> np.ndarray:
        """Noisy (H, W) depth [m] (0 = invalid) from the ideal depth along the optical axis.

        ray_norm: (H, W) length of each pixel's ray direction scaled to unit depth (radial
        distance = depth * ray_norm); cos_incidence: (H, W) |cos| of the ray-normal angle;
        camera_name: picks the camera's fixed bias (`camera_bias`).
        """
        depth, ray_norm = depth.astype(np.float32, copy=False), ray_norm.astype(np.float32, copy=False)
        edges = self.edge_mask(depth, hit)
        multipath = self.multipath_bias(depth, hit, edges)
        depth, flying = self.flying_pixels(depth, hit, edges, rng)
        distance = depth * ray_norm
        cos_incidence = np.clip(cos_incidence.astype(np.float32, copy=False), 1e-3, 1.0)
        std = self.random_std(distance) * (1.0 + self.incidence_gain * (1.0 / cos_incidence - 1.0))
        bias = self.systematic_bias(distance, rng).astype(np.float32, copy=False)
        scale, offset = self.camera_bias(camera_name)
        if scale or offset:
            bias = bias + np.float32(offset) + np.float32(scale) * distance
        measured = distance + bias + multipath + std * rng.standard_normal(depth.shape, dtype=np.float32)
        noisy = np.round(measured / (ray_norm * self.quantisation)) * np.float32(self.quantisation)
        valid = hit & (noisy >= depth_range[0]) & (noisy <= depth_range[1])
        valid &= cos_incidence > np.cos(self.grazing_angle)
        valid &= ~edges | flying
        return np.where(valid, noisy, 0.0).astype(np.float32)


KINECT_ERRORS: dict[str, KinectNoiseModel] = {
    # The defaults: random noise and a per-capture systematic error, no device bias.
    "default": KinectNoiseModel(),
    # A Kinect's device errors on: fixed per-camera scale (0.1 % std) and offset (2 mm std)
    # bias, the per-capture part smaller (a warm camera), a few flying pixels, multipath.
    "kinect": KinectNoiseModel(
        offset_max=0.001,
        field_max=0.002,
        scale_max=0.0003,
        camera_scale_std=0.001,
        camera_offset_std=0.002,
        camera_seed=1,
        flying_pixel_fraction=0.1,
        multipath_max=0.004,
    ),
    # Another device and setting, never tuned on: larger offsets, more flying pixels,
    # stronger multipath, a larger field, noisier.
    "kinect_b": KinectNoiseModel(
        random_std_near=0.002,
        random_std_far=0.02,
        offset_max=0.0015,
        field_max=0.003,
        scale_max=0.0005,
        camera_scale_std=0.0015,
        camera_offset_std=0.003,
        camera_seed=7,
        flying_pixel_fraction=0.3,
        multipath_max=0.008,
        multipath_window=21,
    ),
}
"""Named error settings for tests and benchmarks (`KINECT_ERRORS[name]`)."""
