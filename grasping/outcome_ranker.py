"""Re-ranking the network's best pairs by their chance of lifting the object in physics.

The network's ranking (its pair quality x the two grasps' scores) was learned from
labelled grasps on true meshes, none of which starts inside the object. Its own top
pairs do, at times: a finger in a strip no camera saw (under a lid's lip, behind a
closed carcass's back), a pad on a corner that slips. The outcome ranker is a small
network trained on the physics outcomes of the network's own top pairs (the trial
simulator, normal and with the disturbance cube, on objects of seeds no benchmark uses;
`cell.evaluation.outcomes` collects them, `grasping.train.outcome_ranker` trains it). It
sees what the cloud says around each gripper, twice: as counts and moments in the
gripper's regions (`pair_features`, with the network's ranking) and as the points
themselves in the gripper's frame (`gripper_patches`, read by a PointNet, as learned
grasp evaluators such as PointNetGPD read them). It also sees what the cloud cannot say:
how deep each finger lies where no camera saw (`finger_shadow`; a cloud has no points
inside a closed carcass, so only the cameras' rays tell that a finger there may start in
the object). It gives each pair a chance of lifting;
the predictor orders its best `RERANK_TOP` pairs by it (beyond the paper, whose ranking
is the DA2 quality alone).

Measured (the shipped ranker, `grasping/checkpoints/TRAINING.md`, eleventh session): on
180 held-out objects the top 5 of each ranking's 64 lift 86.2 % (normal) and 72.8 %
(disturbance), against 76.1 / 57.0 % in the network's order; on 360 objects of seeds no
training used (7, 8, 40-47; 5 trials each) the cell's top-1 % is 82.7 % with it and 82.1 %
with the ranker before it (trained on pairs from before the tenth session's turns).

Everything is in the cell frame (z up, the table top below the object), as the
predictor's arm filter is.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.spatial import cKDTree

from grasping.cloud_sampler import FINGER_BOXES
from grasping.distinct_rows import distinct_rows
from grasping.errors import CheckpointError
from grasping.gripper_collision import gripper_boxes
from grasping.visibility import shadow_depth

RANKER_SUFFIX = ".ranker.npz"  # a checkpoint's ranker lies beside it: <checkpoint stem>.ranker.npz
RERANK_TOP = 64  # the network's best pairs the ranker orders (it was trained on such pairs)
NEIGHBOURHOOD = 0.16  # [m] cloud points this near a grasp's origin are looked at
BACK_BANDS = (0.02, 0.04)  # [m] behind a finger's back: the bands [0, 2 cm) and [2, 4 cm)
PAD_BAND = 0.01  # [m] the slice of the closing region next to each pad
TIP_BAND = 0.03  # [m] beyond the fingertips along the approach
BACK_SIDEWAYS = 0.005  # [m] the bands behind a finger reach this far beyond its sides
FINGER = FINGER_BOXES[1]  # the right finger's box: both fingers' boxes mirror each other
PATCH_POINTS = 128  # cloud points a gripper's patch keeps at most
PATCH_HALF_X = 0.12  # [m] the patch box in the grasp frame: across the closing axis, both sides
PATCH_HALF_Y = 0.06  # [m] across the fingers' faces
PATCH_Z = (-0.06, 0.26)  # [m] along the approach: behind the knuckles to beyond the fingertips
PATCH_SCALE = 0.1  # [m] a patch's coordinates are in units of this
# A finger's shadow depth is sampled on its mid-plane, along the approach and across the
# finger (in its box's half extents): the knuckle end to near the tip, both edges.
SHADOW_GRID = (np.linspace(-0.75, 0.75, 4), np.array([-0.6, 0.6]))
SHADOW_CAP = 0.2  # [m] deeper is as unknown: inside a cabinet or behind a whole box
PATCH_GEOMETRY = np.array([PATCH_POINTS, PATCH_HALF_X, PATCH_HALF_Y, *PATCH_Z, PATCH_SCALE])  # kept in the file

GRASP_FEATURES: tuple[str, ...] = (
    "between",  # log(1 + points in the closing region)
    "pad_min",  # log(1 + points next to the emptier pad)
    "pad_max",
    "back_near_min",  # log(1 + points up to 2 cm behind a finger's back), the emptier side
    "back_near_max",
    "back_far_min",  # the same 2-4 cm behind
    "back_far_max",
    "beyond_tips",  # log(1 + points just beyond the fingertips, between the fingers)
    "depth",  # mean approach coordinate of the closing region's points / finger length (0 at the knuckles)
    "offset",  # |mean closing coordinate| of those points / half width: how off-centre the material is
    "spread",  # their spread across the finger (y) / finger half width
    "approach_z",  # the approach axis's z component (-1: from above)
    "closing_z",  # |the closing axis's z component|
    "width",  # [m]
    "height",  # the grasp centre's height above the cloud's lowest point / the cloud's height
    "hidden_min",  # [m] a finger's mean depth in the cloud's shadow (`finger_shadow`), the less hidden finger
    "hidden_max",
)
PAIR_FEATURES: tuple[str, ...] = (
    *(f"{name}_{end}" for name in GRASP_FEATURES for end in ("lo", "hi")),
    "ranking",  # the network's ranking score
    "separation",  # between the grasp centres / the cloud's largest extent
    "midpoint_offset",  # horizontal, the centres' midpoint from the cloud's centroid / largest extent
    "midpoint_height",  # the midpoint's height above the cloud's lowest point / the cloud's height
    "approach_dot",  # of the two approach axes
    "closing_dot",  # |of the two closing axes|
    "length",  # [m] the cloud's horizontal extents along its principal axes, longer first
    "breadth",
    "height_extent",  # [m] its vertical extent
)


def grasp_features(points: np.ndarray, poses: np.ndarray, widths: np.ndarray, viewpoints: np.ndarray) -> np.ndarray:
    """(G, len(GRASP_FEATURES)) what the cloud `points` (N, 3), seen from the cameras at
    `viewpoints` (C, 3), shows around grippers at poses T_frame_grasp (G, 4, 4) and widths
    (G,) [m]."""
    poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
    widths = np.asarray(widths, np.float64).reshape(-1)
    G = len(poses)
    if G == 0:
        return np.zeros((0, len(GRASP_FEATURES)))
    centres, halves = gripper_boxes(widths)
    finger_lo = centres[:, FINGER, 2] - halves[:, FINGER, 2]  # (G,) approach range of the fingers
    finger_hi = centres[:, FINGER, 2] + halves[:, FINGER, 2]
    inner = centres[:, FINGER, 0] - halves[:, FINGER, 0]  # a pad's distance from the axis
    outer = centres[:, FINGER, 0] + halves[:, FINGER, 0]
    half_y = halves[:, FINGER, 1]
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    near = cKDTree(t).sparse_distance_matrix(cKDTree(points), NEIGHBOURHOOD, output_type="ndarray")
    g, n = near["i"].astype(np.int64), near["j"].astype(np.int64)
    local = np.einsum("qi,qij->qj", points[n] - t[g], R[g])  # grasp frame
    x, y, z = local[:, 0], local[:, 1], local[:, 2]
    ax = np.abs(x)
    along = (z >= finger_lo[g]) & (z <= finger_hi[g])
    across = np.abs(y) <= half_y[g]
    between = along & across & (ax < inner[g])

    def count(mask: np.ndarray) -> np.ndarray:
        return np.log1p(np.bincount(g[mask], minlength=G).astype(np.float64))

    def sides(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        left, right = count(mask & (x < 0)), count(mask & (x > 0))
        return np.minimum(left, right), np.maximum(left, right)

    pads = between & (ax >= inner[g] - PAD_BAND)
    behind = along & (np.abs(y) <= half_y[g] + BACK_SIDEWAYS) & (ax > outer[g])
    near_band = behind & (ax <= outer[g] + BACK_BANDS[0])
    far_band = behind & (ax > outer[g] + BACK_BANDS[0]) & (ax <= outer[g] + BACK_BANDS[1])
    tips = across & (ax < outer[g]) & (z > finger_hi[g]) & (z <= finger_hi[g] + TIP_BAND)
    held = np.maximum(np.bincount(g[between], minlength=G).astype(np.float64), 1.0)

    def mean(values: np.ndarray) -> np.ndarray:  # over each gripper's closing region (0 if empty)
        return np.bincount(g[between], values[between], minlength=G) / held

    low, high = float(points[:, 2].min()), float(points[:, 2].max())
    grasp_centre = t + R[:, :, 2] * ((finger_lo + finger_hi) / 2)[:, None]
    columns = {"between": count(between), "beyond_tips": count(tips)}
    columns["pad_min"], columns["pad_max"] = sides(pads)
    columns["back_near_min"], columns["back_near_max"] = sides(near_band)
    columns["back_far_min"], columns["back_far_max"] = sides(far_band)
    columns["depth"] = mean(z - finger_lo[g]) / (finger_hi - finger_lo)
    columns["offset"] = np.abs(mean(x)) / np.maximum(inner, 1e-3)
    columns["spread"] = np.sqrt(mean(y**2)) / half_y
    columns["approach_z"] = R[:, 2, 2]
    columns["closing_z"] = np.abs(R[:, 2, 0])
    columns["width"] = widths
    columns["height"] = (grasp_centre[:, 2] - low) / max(high - low, 1e-3)
    hidden = finger_shadow(points, poses, widths, viewpoints)
    columns["hidden_min"], columns["hidden_max"] = hidden.min(axis=1), hidden.max(axis=1)
    return np.column_stack([columns[name] for name in GRASP_FEATURES])


def pair_features(
    points: np.ndarray, poses: np.ndarray, widths: np.ndarray, ranking: np.ndarray, viewpoints: np.ndarray
) -> np.ndarray:
    """(M, len(PAIR_FEATURES)) float32 features of M pairs (poses (M, 2, 4, 4), widths (M, 2),
    the network's ranking (M,)) on the cloud `points` (N, 3) seen from `viewpoints` (C, 3):
    each grasp feature as the pair's lower and higher value (the pair has no order), then
    the pair's own."""
    points = np.asarray(points, np.float64)
    poses = np.asarray(poses, np.float64).reshape(-1, 2, 4, 4)
    M = len(poses)
    if M == 0:
        return np.zeros((0, len(PAIR_FEATURES)), np.float32)
    grasps, grasp_widths = poses.reshape(-1, 4, 4), np.asarray(widths, np.float64).reshape(-1)
    rows = np.concatenate([grasps.reshape(-1, 16), grasp_widths[:, None]], axis=1)
    first, again = distinct_rows(rows)  # grasps shared by pairs
    single = grasp_features(points, grasps[first], grasp_widths[first], viewpoints)[again]
    single = single.reshape(M, 2, -1)
    lo, hi = single.min(axis=1), single.max(axis=1)
    per_grasp = np.stack([lo, hi], axis=2).reshape(M, -1)
    extents = cloud_extents(points)
    largest = max(float(extents.max()), 1e-3)
    low, high = float(points[:, 2].min()), float(points[:, 2].max())
    centres = poses[:, :, :3, 3]
    midpoint = centres.mean(axis=1)
    centroid = points.mean(axis=0)
    pair = np.column_stack(
        [
            np.asarray(ranking, np.float64).reshape(-1),
            np.linalg.norm(centres[:, 0] - centres[:, 1], axis=1) / largest,
            np.linalg.norm(midpoint[:, :2] - centroid[:2], axis=1) / largest,
            (midpoint[:, 2] - low) / max(high - low, 1e-3),
            np.einsum("mi,mi->m", poses[:, 0, :3, 2], poses[:, 1, :3, 2]),
            np.abs(np.einsum("mi,mi->m", poses[:, 0, :3, 0], poses[:, 1, :3, 0])),
            np.repeat(extents[None], M, axis=0),
        ]
    )
    return np.concatenate([per_grasp, pair], axis=1).astype(np.float32)


def finger_shadow(points: np.ndarray, poses: np.ndarray, widths: np.ndarray, viewpoints: np.ndarray) -> np.ndarray:
    """(G, 2) [m] each finger's mean depth in the shadow of the cloud `points` (N, 3) seen
    from `viewpoints` (C, 3) (`grasping.visibility.shadow_depth`, at most `SHADOW_CAP`),
    over a grid on the finger's mid-plane, for grippers at poses T_frame_grasp (G, 4, 4)
    and widths (G,) [m]. A finger deep in the shadow may start inside the object. No
    cameras (C = 0): none is known hidden (0)."""
    poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
    if len(viewpoints) == 0:
        return np.zeros((len(poses), 2))
    centres, halves = gripper_boxes(np.asarray(widths, np.float64).reshape(-1))
    along, across = np.meshgrid(SHADOW_GRID[0], SHADOW_GRID[1], indexing="ij")
    grid = np.stack([np.zeros(along.size), across.ravel(), along.ravel()], axis=1)  # in half extents
    fingers = centres[:, FINGER_BOXES, None] + grid[None, None] * halves[:, FINGER_BOXES, None]  # (G, 2, S, 3)
    world = np.einsum("gij,gfsj->gfsi", poses[:, :3, :3], fingers) + poses[:, None, None, :3, 3]
    depth = np.minimum(shadow_depth(points, viewpoints, world.reshape(-1, 3)), SHADOW_CAP)
    return depth.reshape(world.shape[:3]).mean(axis=2)


def gripper_patches(points: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cloud around grippers at poses T_frame_grasp (G, 4, 4), in each grasp frame.

    Returns (local (G, PATCH_POINTS, 3) float32, in units of `PATCH_SCALE`; valid
    (G, PATCH_POINTS) bool): the points of `points` (N, 3) inside the patch box
    (`PATCH_HALF_X`, `PATCH_HALF_Y`, `PATCH_Z`), at most `PATCH_POINTS` of them, chosen
    by a fixed per-point key so the same cloud gives the same patch; unused rows are zero
    and not valid.
    """
    points = np.asarray(points, np.float64)
    poses = np.asarray(poses, np.float64).reshape(-1, 4, 4)
    G = len(poses)
    local_out = np.zeros((G, PATCH_POINTS, 3), np.float32)
    valid = np.zeros((G, PATCH_POINTS), bool)
    if G == 0 or len(points) == 0:
        return local_out, valid
    R, t = poses[:, :3, :3], poses[:, :3, 3]
    middle = (PATCH_Z[0] + PATCH_Z[1]) / 2
    reach = float(np.linalg.norm([PATCH_HALF_X, PATCH_HALF_Y, (PATCH_Z[1] - PATCH_Z[0]) / 2]))
    box_centres = t + R[:, :, 2] * middle
    near = cKDTree(box_centres).sparse_distance_matrix(cKDTree(points), reach, output_type="ndarray")
    g, n = near["i"].astype(np.int64), near["j"].astype(np.int64)
    local = np.einsum("qi,qij->qj", points[n] - t[g], R[g])
    inside = (
        (np.abs(local[:, 0]) <= PATCH_HALF_X) & (np.abs(local[:, 1]) <= PATCH_HALF_Y)
        & (local[:, 2] >= PATCH_Z[0]) & (local[:, 2] <= PATCH_Z[1])
    )  # fmt: skip
    g, n, local = g[inside], n[inside], local[inside]
    key = np.random.default_rng(0).permutation(len(points))[n]  # which points a crowded patch keeps
    order = np.lexsort((key, g))
    g, local = g[order], local[order]
    slot = np.arange(len(g)) - np.searchsorted(g, g)  # each point's place within its gripper's patch
    kept = slot < PATCH_POINTS
    local_out[g[kept], slot[kept]] = local[kept] / PATCH_SCALE
    valid[g[kept], slot[kept]] = True
    return local_out, valid


def cloud_extents(points: np.ndarray) -> np.ndarray:
    """(3,) [m] a cloud's length and breadth (along the principal axes of its horizontal
    spread, so a turn about z changes neither) and its height."""
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    _, axes = np.linalg.eigh(xy.T @ xy)
    along = np.ptp(xy @ axes, axis=0)
    return np.array([along.max(), along.min(), np.ptp(points[:, 2])])


Layers = tuple[tuple[np.ndarray, np.ndarray], ...]  # [(W (in, out), b (out,)), ...]


@dataclass(frozen=True)
class OutcomeRanker:
    """An MLP (ReLU between layers, a sigmoid at the end) on standardised `PAIR_FEATURES`,
    and, where it has `point_layers`, on the pair's two gripper patches.

    layers: the head's; mean, std: (F,) of the training features. point_layers: a
    PointNet's per-point MLP (ReLU between layers), max-pooled over a patch's valid
    points (zeros for an empty patch); the head then reads [e_1 + e_2, |e_1 - e_2|,
    features], so the pair has no order. checkpoint_sha: the fingerprint of the network
    weights whose pairs it was trained on (its `ranking` feature is theirs).
    """

    layers: Layers
    mean: np.ndarray
    std: np.ndarray
    checkpoint_sha: str = ""
    point_layers: Layers = ()

    @property
    def reads_patches(self) -> bool:
        return bool(self.point_layers)

    def probability(self, features: np.ndarray, patches: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """(M,) the chance each pair lifts the object, from its features (M, F) and, for a
        ranker that `reads_patches`, its grippers' patches (`pair_patches`: local
        (M, 2, K, 3), valid (M, 2, K))."""
        h = (np.asarray(features, np.float64) - self.mean) / self.std
        if self.reads_patches:
            if patches is None:
                raise ValueError("this outcome ranker reads the grippers' patches: pass pair_patches(...)")
            e = self.patch_embedding(*patches)
            h = np.concatenate([e[:, 0] + e[:, 1], np.abs(e[:, 0] - e[:, 1]), h], axis=1)
        return 1.0 / (1.0 + np.exp(-_mlp(h, self.layers)[:, 0]))

    def patch_embedding(self, local: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """(..., E) the PointNet's embedding of patches local (..., K, 3), valid (..., K)."""
        local, valid = np.asarray(local, np.float32), np.asarray(valid, bool)
        batch = valid.shape[:-1]
        local, valid = local.reshape(-1, PATCH_POINTS, 3), valid.reshape(-1, PATCH_POINTS)
        # A grasp sits in several of a ranking's pairs: each distinct patch is embedded once.
        as_bytes = [np.ascontiguousarray(local).reshape(len(local), -1).view(np.uint8), valid.view(np.uint8)]
        first, again = distinct_rows(np.concatenate(as_bytes, axis=1))
        local, valid = local[first], valid[first]
        counts = valid.sum(axis=-1)
        width = self.point_layers[-1][0].shape[1]
        out = np.zeros((len(counts), width))
        if counts.any():  # the valid points alone, as one 2-D batch (BLAS), then each patch's max
            h = _point_mlp(local[valid], self.point_layers)
            filled = counts > 0
            starts = np.concatenate([[0], np.cumsum(counts[filled])[:-1]])
            out[filled] = np.maximum.reduceat(h, starts, axis=0)
        return out[again].reshape(*batch, width)

    def save(self, path: str | Path) -> None:
        arrays: dict[str, Any] = {
            "mean": self.mean,
            "std": self.std,
            "features": np.array(PAIR_FEATURES),
            "checkpoint_sha": np.array(self.checkpoint_sha),
        }
        if self.reads_patches:
            arrays["patch"] = PATCH_GEOMETRY
        for k, (W, b) in enumerate(self.layers):
            arrays[f"W{k}"], arrays[f"b{k}"] = W, b
        for k, (W, b) in enumerate(self.point_layers):
            arrays[f"P{k}"], arrays[f"p{k}"] = W, b
        np.savez(path, **arrays)


def _point_mlp(points: np.ndarray, layers: Layers) -> np.ndarray:
    """`_mlp` of float32 points (P, 3) through torch, whose threads (one per core) are the
    network's and awake; the cell holds numpy's BLAS to one thread. For 9,000 points on
    2 cores: 12 ms against numpy's 31 ms."""
    x = torch.from_numpy(np.ascontiguousarray(points, np.float32))
    with torch.no_grad():
        for k, (W, b) in enumerate(layers):
            x = torch.addmm(torch.from_numpy(b), x, torch.from_numpy(W))
            if k < len(layers) - 1:
                x = torch.relu(x)
    return x.numpy()


def _mlp(h: np.ndarray, layers: Layers) -> np.ndarray:
    """`h` through linear `layers`, ReLU between them."""
    for k, (W, b) in enumerate(layers):
        h = h @ W + b
        if k < len(layers) - 1:
            h = np.maximum(h, 0.0)
    return h


def pair_patches(points: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """`gripper_patches` of M pairs (poses (M, 2, 4, 4)): local (M, 2, K, 3), valid (M, 2, K)."""
    poses = np.asarray(poses, np.float64).reshape(-1, 2, 4, 4)
    grasps = poses.reshape(-1, 4, 4)
    first, again = distinct_rows(grasps.reshape(-1, 16))  # grasps shared by pairs
    local, valid = gripper_patches(points, grasps[first])
    return local[again].reshape(len(poses), 2, PATCH_POINTS, 3), valid[again].reshape(len(poses), 2, PATCH_POINTS)


def load_ranker(path: str | Path) -> OutcomeRanker:
    """The ranker saved at `path` (.npz of plain arrays: nothing in it is executed)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as error:
        raise CheckpointError(f"outcome ranker {str(path)!r} cannot be read ({error})") from None
    if tuple(str(f) for f in arrays.get("features", ())) != PAIR_FEATURES:
        raise CheckpointError(f"outcome ranker {str(path)!r} was trained on other features than these")
    if any(k.startswith("P") for k in arrays) and not np.array_equal(arrays.get("patch", ()), PATCH_GEOMETRY):
        raise CheckpointError(f"outcome ranker {str(path)!r} was trained on other gripper patches than these")
    sha = str(arrays["checkpoint_sha"]) if "checkpoint_sha" in arrays else ""
    head, point = _layers(arrays, "W", "b", np.float64), _layers(arrays, "P", "p", np.float32)
    return OutcomeRanker(head, arrays["mean"].astype(np.float64), arrays["std"].astype(np.float64), sha, point)


def _layers(arrays: dict[str, np.ndarray], weight: str, bias: str, dtype: type) -> Layers:
    n = sum(1 for k in arrays if k.startswith(weight) and k[len(weight) :].isdigit())
    return tuple((arrays[f"{weight}{k}"].astype(dtype), arrays[f"{bias}{k}"].astype(dtype)) for k in range(n))


def weights_fingerprint(path: str | Path) -> str:
    """A short hash of a checkpoint file's bytes: which weights a ranker (or a record) belongs to."""
    return hashlib.sha1(Path(path).read_bytes()).hexdigest()[:10]


def ranker_path(checkpoint: str | Path) -> Path:
    """Where the ranker trained on `checkpoint`'s pairs is kept: beside it (`RANKER_SUFFIX`)."""
    checkpoint = Path(checkpoint)
    return checkpoint.with_name(checkpoint.stem + RANKER_SUFFIX)


def companion_ranker(checkpoint: str | Path) -> OutcomeRanker | None:
    """The ranker beside `checkpoint` (`ranker_path`) if it was trained on these weights; None
    if there is none. One trained on other weights is left out with a warning: its
    `ranking` feature is another network's."""
    path = ranker_path(checkpoint)
    if not path.is_file():
        return None
    ranker = load_ranker(path)
    if ranker.checkpoint_sha != weights_fingerprint(checkpoint):
        warnings.warn(
            f"outcome ranker {str(path)!r} was trained on other weights than {str(checkpoint)!r}: not used "
            "(train it again: grasping/checkpoints/TRAINING.md)",
            stacklevel=2,
        )
        return None
    return ranker
