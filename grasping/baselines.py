"""Pairing baselines: ranked bimanual pairs from a set of single grasps.

The paper compares BiGraspFormer with single-grasp generators followed by a pairing rule.
Here every baseline pairs the same single grasps (256 candidates, as the paper uses; in
`cell eval` those of the cloud-only sampler `grasping.cloud_sampler`) and differs only
in how it ranks the pairs of them:

- `analytic`: our DA2 bimanual quality (0.5 force closure + 0.4 dexterity + 0.1 torque
  balance, `grasping.quality.bimanual_quality`) of the grasps' contacts and normals about
  a centre of mass, over all pairs — the analogue of the paper's "GPG + DPN-GPD" (an
  analytic sampler, pairs scored for bimanual quality). From a cloud, the contacts are
  the sampler's point pairs, the normals the cloud's, the com `grasping.cloud_sampler.
  estimate_com`'s; the simulator's `oracle` gives the mesh's contacts and the true com.
- `distance`: the two grasps farthest apart (distance between the grasp centres).
- `approach`: the most opposed approach directions (smallest approach dot product); equal
  angles are broken by the larger centre distance.
- `random`: pairs in a random order (seeded).

Each returns `GraspCandidates`: up to `n_pairs` pairs (512 by default), best first, each
pair used once, `origin` the index of the pair in `all_pairs`' order. With
`collision_free` (default) pairs whose grippers overlap each other (`grasping.
gripper_collision.grippers_collide`, the 2F-140's boxes at the grasp widths) are skipped
while walking down the ranking, as any usable pairing rule would.
"""

from __future__ import annotations

import numpy as np

from grasping.candidates import GraspCandidates
from grasping.cloud import check_object_cloud
from grasping.cloud_sampler import estimate_com
from grasping.errors import BaselineError
from grasping.grasp_set import GraspSet
from grasping.gripper_collision import ObjectCollisionModel, grippers_collide
from grasping.quality import DEFAULT_FRICTION, bimanual_quality

N_SINGLE_GRASPS = 256  # single grasp candidates per object, as in the paper
N_PAIRS = 512  # ranked pairs per object, as in the paper
METHODS: tuple[str, ...] = ("analytic", "distance", "approach", "random")


def _check_grasps(grasps: GraspSet) -> None:
    if not isinstance(grasps, GraspSet):
        raise BaselineError(f"pairing needs a GraspSet, got {type(grasps).__name__}")


def all_pairs(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Indices (i, j), i < j, of every unordered pair of `n` grasps: two (n (n - 1) / 2,) arrays."""
    i, j = np.triu_indices(int(n), k=1)
    return i.astype(np.int64), j.astype(np.int64)


def take_ranked(
    grasps: GraspSet,
    i: np.ndarray,
    j: np.ndarray,
    scores: np.ndarray,
    n_pairs: int = N_PAIRS,
    collision_free: bool = True,
    tiebreak: np.ndarray | None = None,
    source: str = "",
) -> GraspCandidates:
    """The best `n_pairs` pairs (i[k], j[k]) by `scores` (higher first).

    Args:
        grasps: the single grasps (N).
        i, j: (P,) indices of the pairs.
        scores: (P,) ranking scores in [0, 1]; they become the pairs' quality.
        n_pairs: most pairs to return.
        collision_free: skip pairs whose grippers overlap.
        tiebreak: optional (P,) secondary key (higher first) for equal scores.
        source: the candidates' source name.
    Returns:
        the pairs, best first; `origin` holds each one's k.
    """
    if n_pairs < 1:
        raise BaselineError(f"n_pairs = {n_pairs!r}; need at least 1")
    scores = np.asarray(scores, dtype=np.float64)
    if len(scores) == 0:
        return GraspCandidates.empty(source)
    keys = (-scores,) if tiebreak is None else (-np.asarray(tiebreak, dtype=np.float64), -scores)
    order = np.lexsort(keys)  # last key is primary
    if collision_free:
        chosen: list[np.ndarray] = []
        found = 0
        step = max(2 * n_pairs, 256)
        for start in range(0, len(order), step):
            block = order[start : start + step]
            collide = grippers_collide(
                grasps.poses[i[block]], grasps.widths[i[block]], grasps.poses[j[block]], grasps.widths[j[block]]
            )
            chosen.append(block[~collide])
            found += int((~collide).sum())
            if found >= n_pairs:
                break
        picked = np.concatenate(chosen)[:n_pairs]
    else:
        picked = order[:n_pairs]
    poses = np.stack([grasps.poses[i[picked]], grasps.poses[j[picked]]], axis=1)
    widths = np.stack([grasps.widths[i[picked]], grasps.widths[j[picked]]], axis=1)
    return GraspCandidates(poses, widths, np.clip(scores[picked], 0.0, 1.0), source, picked)


def distance_pairs(grasps: GraspSet, n_pairs: int = N_PAIRS, collision_free: bool = True) -> GraspCandidates:
    """Pairs ranked by the distance between their grasp centres, farthest first.

    Quality = distance / largest distance of any pair.
    """
    _check_grasps(grasps)
    i, j = all_pairs(len(grasps))
    centres = grasps.centers
    d = np.linalg.norm(centres[i] - centres[j], axis=-1)  # (P,)
    scores = d / d.max() if len(d) and d.max() > 0 else d
    return take_ranked(grasps, i, j, scores, n_pairs, collision_free, source="distance")


def approach_pairs(grasps: GraspSet, n_pairs: int = N_PAIRS, collision_free: bool = True) -> GraspCandidates:
    """Pairs ranked by how opposed their approach directions are, most opposed first.

    Quality = (1 - a_i . a_j) / 2 (1 for exactly opposed approaches); ties go to the pair
    whose centres are farther apart.
    """
    _check_grasps(grasps)
    i, j = all_pairs(len(grasps))
    a = grasps.approaches
    cos = np.einsum("pk,pk->p", a[i], a[j])
    scores = (1.0 - cos) / 2.0
    centres = grasps.centers
    distance = np.linalg.norm(centres[i] - centres[j], axis=-1)
    # Round the angle score so numerically equal angles tie and the distance decides.
    return take_ranked(grasps, i, j, np.round(scores, 6), n_pairs, collision_free, tiebreak=distance, source="approach")


def random_pairs(
    grasps: GraspSet, rng: np.random.Generator, n_pairs: int = N_PAIRS, collision_free: bool = True
) -> GraspCandidates:
    """Pairs in a random order (quality = a uniform random score, decreasing with rank)."""
    _check_grasps(grasps)
    if not isinstance(rng, np.random.Generator):
        raise BaselineError(f"random pairing needs a numpy Generator, got {type(rng).__name__}")
    i, j = all_pairs(len(grasps))
    return take_ranked(grasps, i, j, rng.random(len(i)), n_pairs, collision_free, source="random")


def grasp_contacts(mesh: object, grasps: GraspSet) -> tuple[np.ndarray, np.ndarray]:
    """Where each grasp's pads meet the mesh when closing: contacts and outward normals.

    A ray from each pad's centre (at the grasp width, GRASP_DEPTH along z) along the
    closing direction toward the other pad; its first hit within the width is the
    contact. Pads that would close on nothing get the grasp centre and a zero normal
    (which scores no force closure).

    Returns:
        contacts (N, 2, 3) [m] and normals (N, 2, 3), left (-x) pad first, mesh frame.
    """
    model = mesh if isinstance(mesh, ObjectCollisionModel) else ObjectCollisionModel(mesh)
    n = len(grasps)
    closing = grasps.closings  # (N, 3)
    centres = grasps.centers  # (N, 3)
    half = grasps.widths[:, None] / 2
    origins = np.concatenate([centres - half * closing, centres + half * closing])  # (2N, 3)
    directions = np.concatenate([closing, -closing])
    t_hit, normals = model.cast_rays(origins, directions)
    hit = t_hit <= np.concatenate([grasps.widths, grasps.widths]) + 1e-6
    points = np.where(hit[:, None], origins + np.where(hit, t_hit, 0.0)[:, None] * directions,
                      np.concatenate([centres, centres]))  # fmt: skip
    normals = np.where(hit[:, None], normals, 0.0)
    contacts = np.stack([points[:n], points[n:]], axis=1)
    return contacts, np.stack([normals[:n], normals[n:]], axis=1)


def analytic_pairs(
    grasps: GraspSet,
    com: np.ndarray,
    contacts: np.ndarray,
    normals: np.ndarray,
    n_pairs: int = N_PAIRS,
    collision_free: bool = True,
    friction: float | None = None,
    source: str = "analytic",
) -> GraspCandidates:
    """Pairs ranked by the analytic DA2 bimanual quality (`grasping.quality.bimanual_quality`).

    Args:
        grasps: N single grasps.
        com: (3,) centre of mass [m].
        contacts: (N, 2, 3) each grasp's two contact points [m] (left pad first).
        normals: (N, 2, 3) outward surface normals at the contacts.
        friction: Coulomb coefficient of the quality (default: `grasping.quality`'s).
    All in one frame.
    """
    _check_grasps(grasps)

    contacts = np.asarray(contacts, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    if contacts.shape != (len(grasps), 2, 3) or normals.shape != contacts.shape:
        raise BaselineError(
            f"analytic pairing needs contacts and normals of shape ({len(grasps)}, 2, 3); "
            f"got {contacts.shape} and {normals.shape}"
        )
    i, j = all_pairs(len(grasps))
    if len(i) == 0:
        return GraspCandidates.empty(source)
    quality = bimanual_quality(
        np.concatenate([contacts[i], contacts[j]], axis=1),
        np.concatenate([normals[i], normals[j]], axis=1),
        np.asarray(com, dtype=np.float64),
        DEFAULT_FRICTION if friction is None else friction,
    ).quality
    return take_ranked(grasps, i, j, quality, n_pairs, collision_free, source=source)


def check_cloud(points: np.ndarray) -> np.ndarray:
    """`points` as a finite (N, 3) float array (`grasping.cloud`'s rule), or `InvalidCloudError`."""
    return check_object_cloud(points)


def baseline_pairs(
    method: str,
    grasps: GraspSet,
    points: np.ndarray,
    rng: np.random.Generator,
    n_pairs: int = N_PAIRS,
    com: np.ndarray | None = None,
    collision_free: bool = True,
    contacts: np.ndarray | None = None,
    normals: np.ndarray | None = None,
) -> GraspCandidates:
    """Ranked pairs of `grasps` by baseline `method` (one of `METHODS`), from the cloud alone.

    Args:
        points: (N, 3) the object cloud in the grasps' frame; its `estimate_com` stands in
            for the centre of mass when `com` is not given.
        contacts, normals: (G, 2, 3) the grasps' contact points and outward normals, which
            "analytic" needs (the samplers give them).
    """
    points = check_cloud(points)
    if method not in METHODS:
        raise BaselineError(f"pairing baseline {method!r} is unknown. Available baselines: {list(METHODS)}")
    if method == "distance":
        return distance_pairs(grasps, n_pairs, collision_free)
    if method == "approach":
        return approach_pairs(grasps, n_pairs, collision_free)
    if method == "random":
        return random_pairs(grasps, rng, n_pairs, collision_free)
    if contacts is None or normals is None:
        raise BaselineError("the 'analytic' baseline needs the grasps' contacts and normals (from the sampler)")
    if com is None:
        com = estimate_com(points)
    return analytic_pairs(grasps, com, contacts, normals, n_pairs, collision_free)
