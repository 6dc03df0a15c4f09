"""Re-ranking the network's best pairs by their chance of lifting the object in physics.

The network's ranking (its pair quality x the two grasps' scores) was learned from
labelled grasps on true meshes, none of which starts inside the object. Its own top
pairs do, at times: a finger in a strip no camera saw (under a lid's lip, behind a
closed carcass's back), a pad on a corner that slips. The outcome ranker is a small
MLP trained on the physics outcomes of the network's own top pairs (the trial
simulator, normal and with the disturbance cube, on objects of seeds no benchmark uses;
`cell.evaluation.outcomes` collects them, `grasping.train.outcome_ranker` trains it). It
sees what the cloud says around each gripper (`pair_features`) and the network's
ranking, and gives each pair a chance of lifting; the predictor orders its best
`RERANK_TOP` pairs by it (beyond the paper, whose ranking is the DA2 quality alone).

Measured (the shipped ranker, `grasping/checkpoints/TRAINING.md`): on 144 held-out
objects the top 5 of each ranking's 64 lift 78.7 % (normal) and 61.4 % (disturbance)
against 71.2 / 51.0 % in the network's order; what it leans on most is how far the pair's
midpoint is from the cloud's centroid and how off-centre the material between the pads
sits.

Everything is in the cell frame (z up, the table top below the object), as the
predictor's arm filter is.
"""

from __future__ import annotations

import hashlib
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from grasping.cloud_sampler import FINGER_BOXES
from grasping.errors import CheckpointError
from grasping.gripper_collision import gripper_boxes

RANKER_SUFFIX = ".ranker.npz"  # a checkpoint's ranker lies beside it: <checkpoint stem>.ranker.npz
RERANK_TOP = 64  # the network's best pairs the ranker orders (it was trained on such pairs)
NEIGHBOURHOOD = 0.16  # [m] cloud points this near a grasp's origin are looked at
BACK_BANDS = (0.02, 0.04)  # [m] behind a finger's back: the bands [0, 2 cm) and [2, 4 cm)
PAD_BAND = 0.01  # [m] the slice of the closing region next to each pad
TIP_BAND = 0.03  # [m] beyond the fingertips along the approach
BACK_SIDEWAYS = 0.005  # [m] the bands behind a finger reach this far beyond its sides
FINGER = FINGER_BOXES[1]  # the right finger's box: both fingers' boxes mirror each other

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


def grasp_features(points: np.ndarray, poses: np.ndarray, widths: np.ndarray) -> np.ndarray:
    """(G, len(GRASP_FEATURES)) what the cloud `points` (N, 3) shows around grippers at
    poses T_frame_grasp (G, 4, 4) and widths (G,) [m]."""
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
    return np.column_stack([columns[name] for name in GRASP_FEATURES])


def pair_features(points: np.ndarray, poses: np.ndarray, widths: np.ndarray, ranking: np.ndarray) -> np.ndarray:
    """(M, len(PAIR_FEATURES)) float32 features of M pairs (poses (M, 2, 4, 4), widths (M, 2),
    the network's ranking (M,)) on the cloud `points` (N, 3): each grasp feature as the
    pair's lower and higher value (the pair has no order), then the pair's own."""
    points = np.asarray(points, np.float64)
    poses = np.asarray(poses, np.float64).reshape(-1, 2, 4, 4)
    M = len(poses)
    if M == 0:
        return np.zeros((0, len(PAIR_FEATURES)), np.float32)
    single = grasp_features(points, poses.reshape(-1, 4, 4), np.asarray(widths).reshape(-1)).reshape(M, 2, -1)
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


def cloud_extents(points: np.ndarray) -> np.ndarray:
    """(3,) [m] a cloud's length and breadth (along the principal axes of its horizontal
    spread, so a turn about z changes neither) and its height."""
    xy = points[:, :2] - points[:, :2].mean(axis=0)
    _, axes = np.linalg.eigh(xy.T @ xy)
    along = np.ptp(xy @ axes, axis=0)
    return np.array([along.max(), along.min(), np.ptp(points[:, 2])])


@dataclass(frozen=True)
class OutcomeRanker:
    """An MLP (ReLU between layers, a sigmoid at the end) on standardised `PAIR_FEATURES`.

    layers: [(W (in, out), b (out,)), ...]; mean, std: (F,) of the training features.
    checkpoint_sha: the fingerprint of the network weights whose pairs it was trained on
    (its `ranking` feature is theirs).
    """

    layers: tuple[tuple[np.ndarray, np.ndarray], ...]
    mean: np.ndarray
    std: np.ndarray
    checkpoint_sha: str = ""

    def probability(self, features: np.ndarray) -> np.ndarray:
        """(M,) the chance each pair lifts the object, from its features (M, F)."""
        h = (np.asarray(features, np.float64) - self.mean) / self.std
        for k, (W, b) in enumerate(self.layers):
            h = h @ W + b
            if k < len(self.layers) - 1:
                h = np.maximum(h, 0.0)
        return 1.0 / (1.0 + np.exp(-h[:, 0]))

    def save(self, path: str | Path) -> None:
        arrays = {
            "mean": self.mean,
            "std": self.std,
            "features": np.array(PAIR_FEATURES),
            "checkpoint_sha": np.array(self.checkpoint_sha),
        }
        for k, (W, b) in enumerate(self.layers):
            arrays[f"W{k}"], arrays[f"b{k}"] = W, b
        np.savez(path, **arrays)


def load_ranker(path: str | Path) -> OutcomeRanker:
    """The ranker saved at `path` (.npz of plain arrays: nothing in it is executed)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {k: data[k] for k in data.files}
    except (OSError, ValueError) as error:
        raise CheckpointError(f"outcome ranker {str(path)!r} cannot be read ({error})") from None
    if tuple(str(f) for f in arrays.get("features", ())) != PAIR_FEATURES:
        raise CheckpointError(f"outcome ranker {str(path)!r} was trained on other features than these")
    n = sum(1 for k in arrays if k.startswith("W"))
    layers = tuple((arrays[f"W{k}"].astype(np.float64), arrays[f"b{k}"].astype(np.float64)) for k in range(n))
    sha = str(arrays["checkpoint_sha"]) if "checkpoint_sha" in arrays else ""
    return OutcomeRanker(layers, arrays["mean"].astype(np.float64), arrays["std"].astype(np.float64), sha)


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
