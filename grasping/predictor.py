"""Inference with BiGraspFormer: a cloud in the caller's frame in, ranked bimanual grasps out.

The wrapper owns the input normalisation (the same as in training): a deterministic
subsample to the network's N points, centring at the centroid and scaling into the unit
ball. It also turns the cloud about the vertical so that its principal horizontal axis
is +x (`canonical_yaw`): the network is not rotation-equivariant by construction, and it
was trained on every yaw, so feeding it one canonical yaw per object makes the predictor
exactly equivariant to turning the object on the table, as centring makes it to moving
it. Grasps come back in the caller's frame: rotated back, scaled back, the centroid
added, rotations re-orthonormalised in float64.

More views (`views` > 1) run the network as a batch on copies of the canonical cloud
turned by 2 pi k / views about the vertical and pool their pairs, ranked by predicted
quality: each turn is a different sample of the learnt grasp distribution (the network
saw every yaw in training), so the ranking holds more distinct pairs for a planner to
walk, at the cost of one batched forward pass.

The anchored heads' pairs are then ordered, the best `RERANK_TOP` of them, by the outcome
ranker trained on the physics outcomes of the network's own pairs (`grasping.outcome_ranker`),
those whose grasp line passes far from the cloud's centroid after the others
(`PairSelection.max_balance_offset`).

Frames: "caller" is the frame of the input points (z must be the table normal for the
yaw canonicalisation to mean "turning the object on the table"); "canonical" is the
normalised, yaw-turned frame the network sees.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from importlib import resources
from pathlib import Path
from typing import NamedTuple, cast

import numpy as np
import torch

from grasping.candidates import GraspCandidates
from grasping.cloud import check_object_cloud
from grasping.cloud_sampler import points_in_gripper
from grasping.errors import CheckpointError, GraspingError, InvalidCloudError
from grasping.grasp import BimanualGrasp
from grasping.model.anchored import PAIR_OUTPUTS
from grasping.model.bigraspformer import Network
from grasping.model.checkpoint import load_checkpoint
from grasping.model.grasp_geometry import orthonormalize
from grasping.model.normalization import NormalizedCloud, normalize, subsample
from grasping.outcome_ranker import RERANK_TOP, OutcomeRanker, companion_ranker, pair_features, pair_patches
from grasping.pair_selection import (
    DEFAULT_WIDTH_MARGIN,
    PairSelection,
    admissible_pairs,
    balance_offsets,
    candidate_grasps,
    rank_pairs,
)
from robots import robotiq_2f140 as gripper
from spatial import pose, yaw_rotation

ArmFilter = Callable[[np.ndarray, np.ndarray], np.ndarray]
"""(poses (K, 4, 4) T_frame_grasp, widths (K,) [m]) -> (K, 2) bool: which of the two arms
can take each grasp (the planner's cheap per-grasp checks: reach, approach, table)."""

DEFAULT_CHECKPOINT = "bigraspformer_small.pt"
SCREEN_POOL = 2  # proposals screened before pairing: this many times `max_grasps`, best scores first
MAX_TURNED = 128  # of those failing the screen, the best-scored this many are tried turned about their closing axis
EXTENT_RANGE = (0.1, 3.0)  # [m], largest side of the bounding box (see check_cloud)


class Screening(NamedTuple):
    """Grasps as judged for pairing: the A anchored proposals (some maybe turned), then any
    turned copies of them. poses (G, 4, 4), usable (G,), arm_ok (G, 2) or None (no arm
    filter), failed (R,) the indices of the best-scored proposals that failed, at most
    `MAX_TURNED` (those worth turning), source (G,) the proposal each grasp is (itself for
    the first A, the one it was turned from for a copy)."""

    poses: np.ndarray
    usable: np.ndarray
    arm_ok: np.ndarray | None
    failed: np.ndarray
    source: np.ndarray


class Prediction(NamedTuple):
    """Raw predictions in the caller's frame, pairs sorted by quality (best first).

    pair_poses: (M, 2, 4, 4) T_frame_grasp; pair_widths: (M, 2) [m]; quality: (M,);
    single_poses: (K, 4, 4); single_widths: (K,) [m] (the proposer's grasps, unsorted).
    """

    pair_poses: np.ndarray
    pair_widths: np.ndarray
    quality: np.ndarray
    single_poses: np.ndarray
    single_widths: np.ndarray


def canonical_yaw(points: np.ndarray) -> float:
    """Yaw [rad] of the principal horizontal axis of centred points (N, 3).

    The axis is the leading eigenvector of the xy covariance, its sign chosen so that
    the points' third moment along it is positive; the result turns with the cloud, so
    R_z(-yaw) maps a cloud and any yawed copy of it onto the same canonical cloud
    (up to degenerate cases: a round or four-fold symmetric footprint, or a footprint
    symmetric about its minor axis, where any of the candidate yaws is as good).
    """
    xy = points[:, :2]
    _, vectors = np.linalg.eigh(xy.T @ xy / len(xy))
    axis = vectors[:, 1]
    if np.sum((xy @ axis) ** 3) < 0:
        axis = -axis
    return float(np.arctan2(axis[1], axis[0]))


def check_cloud(points: np.ndarray) -> np.ndarray:
    """The cloud as float64 (N, 3), or `InvalidCloudError` saying what is wrong.

    A bimanual object's cloud needs `grasping.cloud.MIN_POINTS` finite points and a largest
    bounding-box side within `EXTENT_RANGE` [m]: smaller is one hand's object (or
    noise), larger is a room, not an object on the table (or millimetres, not metres).
    """
    points = check_object_cloud(points)
    extent = float((points.max(0) - points.min(0)).max())
    if not EXTENT_RANGE[0] <= extent <= EXTENT_RANGE[1]:
        raise InvalidCloudError(
            f"the point cloud's largest extent is {extent:.3f} m; a bimanual object spans "
            f"{EXTENT_RANGE[0]}-{EXTENT_RANGE[1]} m (are the units metres?)"
        )
    return points


def turn_angles(turns: int) -> np.ndarray:
    """The other turns of a grasp about its closing axis when `turns` divide the full turn,
    nearest first: 45, -45, 90, -90, 135, -135, 180 deg for 8; none for 1."""
    if turns < 1:
        raise GraspingError(f"turns must be a positive number of rotations, got {turns}")
    k = np.arange(1, turns)
    angles = np.angle(np.exp(2j * np.pi * k / turns))  # wrapped into (-pi, pi]
    return angles[np.lexsort((-angles, np.abs(angles)))]


def turned_about_closing(poses: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(N, K, 4, 4) grasps (N, 4, 4) T_frame_grasp turned by each of `angles` (K,) [rad]
    about their closing axis (x) through the pad centre: the same contacts, another approach."""
    c, s = np.cos(angles), np.sin(angles)
    turn = np.zeros((len(angles), 3, 3))
    turn[:, 0, 0] = 1.0
    turn[:, 1, 1], turn[:, 1, 2], turn[:, 2, 1], turn[:, 2, 2] = c, -s, s, c
    R = np.einsum("nij,kjl->nkil", poses[:, :3, :3], turn)
    centre = poses[:, :3, 3] + gripper.GRASP_DEPTH * poses[:, :3, 2]
    out = np.zeros((len(poses), len(angles), 4, 4))
    out[..., :3, :3] = R
    out[..., :3, 3] = centre[:, None] - gripper.GRASP_DEPTH * R[..., :, 2]
    out[..., 3, 3] = 1.0
    return out


class GraspPredictor:
    """A trained BiGraspFormer ready for inference (eval mode, no gradients).

    Args:
        model: the network (either head, `grasping.model.build_model`).
        device: where it runs.
        seed: seeds the subsample of the input cloud; the same cloud gives the same
            grasps on every call.
        checkpoint: metadata of the checkpoint it came from (informational).
        use_canonical_yaw: turn the cloud to its canonical yaw before the network (see
            the module docstring); False feeds the caller's yaw as is.
        views: DETR heads: yaw turns of the cloud whose predictions are pooled (module
            docstring). The anchored heads take one view: their proposals sit on the
            cloud's own points whatever the yaw (pooling two turns' pairs was tried: with
            the outcome ranker the cell's top-1 % on the tuning objects fell 79.4 -> 77.0).
        selection: anchored heads: how pairs are chosen among the proposals
            (`grasping.pair_selection`).
        width_margin: anchored heads: [m] opened beyond the predicted width on each side.
        ranker: anchored heads: the outcome ranker that orders the best `RERANK_TOP` pairs
            by their chance of lifting (`grasping.outcome_ranker`; `load_model` loads the
            one trained on the checkpoint's pairs, kept beside it). None: the network's
            ranking.
    """

    def __init__(
        self,
        model: Network,
        device: str | torch.device = "cpu",
        seed: int = 0,
        checkpoint: dict | None = None,
        use_canonical_yaw: bool = True,
        views: int = 1,
        selection: PairSelection = PairSelection(),
        width_margin: float = DEFAULT_WIDTH_MARGIN,
        ranker: OutcomeRanker | None = None,
    ):
        if views < 1:
            raise GraspingError(f"views must be a positive number of yaw turns, got {views}")
        if not (np.isfinite(width_margin) and 0 <= width_margin <= 0.03):
            raise GraspingError(f"width_margin must be within [0, 0.03] m per side, got {width_margin!r}")
        self.views = int(views)
        self.device = torch.device(device)
        self.model = model.to(self.device).eval()
        self.seed = seed
        self.checkpoint = checkpoint or {}
        self.use_canonical_yaw = use_canonical_yaw
        self.selection = selection
        self.width_margin = float(width_margin)
        self.ranker = ranker  # orders the best `RERANK_TOP` anchored pairs (None: the network's ranking)

    @property
    def n_points(self) -> int:
        return self.model.config.n_points

    @property
    def anchored(self) -> bool:
        return self.model.config.head == "anchored"

    def _canonical(self, points: np.ndarray) -> tuple[NormalizedCloud, float]:
        """The checked, subsampled, normalised cloud and its canonical yaw [rad]."""
        points = check_cloud(points)
        cloud = normalize(subsample(points, self.n_points, np.random.default_rng(self.seed)))
        return cloud, canonical_yaw(cloud.points) if self.use_canonical_yaw else 0.0

    @torch.no_grad()
    def predict_candidates(
        self, points: np.ndarray, n_pairs: int | None = None, arm_filter: ArmFilter | None = None,
        viewpoints: np.ndarray | None = None,
    ) -> GraspCandidates:  # fmt: skip
        """Ranked bimanual pairs for one (N, 3) cloud [m] in any frame, in that frame.

        Args:
            n_pairs: at most this many pairs (None: all the network ranks).
            arm_filter: anchored heads: which arm can take each proposal (`ArmFilter`);
                pairs no arm assignment can execute are not ranked. None: no filter.
            viewpoints: (C, 3) [m] where the cameras that saw the cloud stand, in its frame:
                the outcome ranker reads which fingers lie where no camera saw
                (`grasping.visibility`). None: none is known hidden.
        """
        if n_pairs is not None and n_pairs < 1:
            raise InvalidCloudError(f"n_pairs must be a positive number of pairs or None, got {n_pairs}")
        if viewpoints is not None:
            viewpoints = np.asarray(viewpoints, np.float64)
            if viewpoints.ndim != 2 or viewpoints.shape[1] != 3 or not np.all(np.isfinite(viewpoints)):
                raise InvalidCloudError(f"viewpoints must be finite camera positions (C, 3), got {viewpoints.shape}")
        if self.anchored:
            return self._anchored_candidates(points, n_pairs, arm_filter, viewpoints)
        p = self.predict_arrays(points)
        return GraspCandidates(p.pair_poses, p.pair_widths, np.clip(p.quality, 0.0, 1.0), "bigraspformer").top(n_pairs)

    def _screen(
        self, points: np.ndarray, poses: np.ndarray, widths: np.ndarray, score: np.ndarray, arm_filter: ArmFilter | None
    ) -> Screening:
        """The A proposals judged as predicted (`Screening`).

        Only the proposals pairing could consider are judged (the best-scored
        `SCREEN_POOL` x `max_grasps` above `min_score`; the rest are not usable), by
        `_judge`.
        """
        pool_size = SCREEN_POOL * self.selection.max_grasps
        pool = candidate_grasps(score, np.ones(len(score), bool), replace(self.selection, max_grasps=pool_size))
        usable = np.zeros(len(score), bool)
        arm_ok = None if arm_filter is None else np.zeros((len(score), 2), bool)
        passed, pool_arm_ok = self._judge(points, poses[pool], widths[pool], arm_filter)
        usable[pool] = passed
        if arm_ok is not None:
            arm_ok[pool] = pool_arm_ok
        return Screening(poses, usable, arm_ok, pool[~passed][:MAX_TURNED], np.arange(len(score)))

    def _turned(
        self, points: np.ndarray, screening: Screening, widths: np.ndarray, arm_filter: ArmFilter | None
    ) -> Screening:
        """`screening` with its failed proposals tried turned about their closing axis in
        steps of a full turn / `PairSelection.turns` (the same two contacts, the gripper
        coming from another side, as the dense labels' rotations are): the nearest turn
        that passes `_judge` replaces the proposal's pose and makes it usable."""
        retry, angles = screening.failed, turn_angles(self.selection.turns)
        if len(retry) == 0 or len(angles) == 0:
            return screening
        turned = turned_about_closing(screening.poses[retry], angles)  # (R, K, 4, 4), nearest turn first
        ok, turned_arm_ok = self._judge(
            points, turned.reshape(-1, 4, 4), np.repeat(widths[retry], len(angles)), arm_filter
        )
        ok = ok.reshape(len(retry), len(angles))
        found = ok.any(axis=1)
        first = ok.argmax(axis=1)[found]
        rescued = retry[found]
        poses, usable = screening.poses.copy(), screening.usable.copy()
        poses[rescued] = turned[found, first]
        usable[rescued] = True
        arm_ok = screening.arm_ok
        if arm_ok is not None and turned_arm_ok is not None:
            arm_ok = arm_ok.copy()
            arm_ok[rescued] = turned_arm_ok.reshape(len(retry), len(angles), 2)[found, first]
        return Screening(poses, usable, arm_ok, retry[~found], screening.source)

    def _with_turned_copies(
        self, points: np.ndarray, screening: Screening, widths: np.ndarray, score: np.ndarray,
        arm_filter: ArmFilter | None,
    ) -> Screening:  # fmt: skip
        """`screening` with every turn about the closing axis (`PairSelection.turns`) of each
        proposal pairing would choose (`candidate_grasps`) that passes `_judge` appended as
        a grasp of its own: the proposal's two contacts, its score and its pair features,
        another approach. Each copy is another way to take the same contacts, so the
        outcome ranker and the planner get more than one arm pose to try where few pairs pass."""
        chosen = candidate_grasps(score, screening.usable, self.selection)
        angles = turn_angles(self.selection.turns)
        if len(chosen) == 0 or len(angles) == 0:
            return screening
        turned = turned_about_closing(screening.poses[chosen], angles).reshape(-1, 4, 4)
        source = np.repeat(chosen, len(angles))
        ok, turned_arm_ok = self._judge(points, turned, widths[source], arm_filter)
        arm_ok = screening.arm_ok
        if arm_ok is not None and turned_arm_ok is not None:
            arm_ok = np.concatenate([arm_ok, turned_arm_ok[ok]])
        return Screening(
            np.concatenate([screening.poses, turned[ok]]), np.concatenate([screening.usable, np.ones(int(ok.sum()), bool)]),
            arm_ok, screening.failed, np.concatenate([screening.source, source[ok]]),
        )  # fmt: skip

    def _judge(
        self, points: np.ndarray, poses: np.ndarray, widths: np.ndarray, arm_filter: ArmFilter | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """(passes (N,), arm_ok (N, 2) or None) of N grasps: no observed point inside the
        gripper's boxes at its width (`cloud_margin`; such a gripper would start inside the
        object), then `arm_filter`, which may be costly, on those left."""
        passes = np.ones(len(poses), bool)
        if self.selection.cloud_margin is not None and len(poses):
            passes = ~points_in_gripper(
                points, poses, widths, self.selection.cloud_margin, finger_clearance=self.selection.finger_clearance
            )
        if arm_filter is None:
            return passes, None
        arm_ok = np.zeros((len(poses), 2), bool)
        judged = np.flatnonzero(passes)
        if len(judged):
            arm_ok[judged] = np.asarray(arm_filter(poses[judged], widths[judged]), bool).reshape(len(judged), 2)
        return arm_ok.any(axis=1), arm_ok

    def _pairs(
        self, screening: Screening, widths: np.ndarray, centres: np.ndarray, score: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """(i (P,), j (P,)): the admissible pairs of the usable grasps (rows of `screening`),
        unranked: the proposals `candidate_grasps` chooses and the turned copies of those.
        widths, centres and score are the A proposals'."""
        n_proposals = len(score)
        chosen = candidate_grasps(score, screening.usable[:n_proposals], self.selection)
        copies = n_proposals + np.flatnonzero(np.isin(screening.source[n_proposals:], chosen))
        chosen = np.concatenate([chosen, copies])
        ii, jj = np.triu_indices(len(chosen), k=1)
        i, j = chosen[ii], chosen[jj]
        source = screening.source
        ok = admissible_pairs(
            screening.poses, widths[source], centres[source], i, j, screening.arm_ok, self.selection.min_distance
        )
        return i[ok], j[ok]

    def _anchored_candidates(
        self, points: np.ndarray, n_pairs: int | None, arm_filter: ArmFilter | None, viewpoints: np.ndarray | None
    ) -> GraspCandidates:
        cloud, yaw = self._canonical(points)
        R = yaw_rotation(yaw)
        x = torch.as_tensor((cloud.points @ R)[None], dtype=torch.float32, device=self.device)
        scale = torch.full((1,), cloud.scale, dtype=torch.float32, device=self.device)
        out = self.model(x, scale)
        frame = (R, cloud.centre, cloud.scale)
        poses = self._poses(out["single_rotation"][0], out["single_translation"][0], *frame)  # (A, 4, 4)
        widths = np.minimum(self._widths(out["single_width"][0]) + 2 * self.width_margin, gripper.MAX_OPENING)
        centres = (out["single_centre"][0].double().cpu().numpy() * cloud.scale) @ R.T + cloud.centre
        score = torch.sigmoid(out["single_score"][0]).double().cpu().numpy()
        points = check_cloud(points)
        screening = self._screen(points, poses, widths, score, arm_filter)
        i, j = self._pairs(screening, widths, centres, score)
        if len(i) < self.selection.turn_below_pairs and self.selection.turns > 1:
            screening = self._turned(points, screening, widths, arm_filter)
            i, j = self._pairs(screening, widths, centres, score)
        if len(i) < self.selection.copy_below_pairs and self.selection.turns > 1:
            screening = self._with_turned_copies(points, screening, widths, score, arm_filter)
            i, j = self._pairs(screening, widths, centres, score)
        if len(i) == 0:
            return GraspCandidates.empty("bigraspformer")
        a, b = screening.source[i], screening.source[j]  # the proposals: a copy has its proposal's features
        pair_index = [torch.as_tensor(v[None], dtype=torch.long, device=self.device) for v in (a, b)]
        logits = self.model.pair_logits(out, *pair_index, scale)[0]  # (P, 2): quality, lift
        quality = torch.sigmoid(logits[:, PAIR_OUTPUTS.index(self.model.config.ranking)]).double().cpu().numpy()
        ranking = quality * score[a] * score[b]
        # Asked for n_pairs, the caller gets them all if there are that many admissible; asked
        # for all, only those the per-grasp cap lets through (thousands otherwise), unless there
        # are copies: then few pairs passed, and every one is worth a planner's try. The cap
        # counts a copy as its proposal, so that one proposal's turns do not fill the ranks.
        copied = len(screening.source) > len(score)
        keep = rank_pairs(
            a, b, ranking, n_pairs or len(i), self.selection.max_pairs_per_grasp, fill=n_pairs is not None or copied
        )
        i, j = i[keep], j[keep]
        candidates = GraspCandidates(
            np.stack([screening.poses[i], screening.poses[j]], axis=1),
            np.stack([widths[screening.source[i]], widths[screening.source[j]]], axis=1),
            np.clip(ranking[keep], 0.0, 1.0), "bigraspformer",
        )  # fmt: skip
        return candidates if self.ranker is None else self._reranked(points, candidates, viewpoints)

    def _reranked(
        self, points: np.ndarray, candidates: GraspCandidates, viewpoints: np.ndarray | None
    ) -> GraspCandidates:
        """`candidates` with the best `RERANK_TOP` ordered by the outcome ranker's chance of
        lifting, those off balance (`PairSelection.max_balance_offset`) after the others;
        their quality becomes the chance, never above a pair before them. The rest follow
        as they were."""
        head = candidates.top(RERANK_TOP)
        ranker = cast(OutcomeRanker, self.ranker)
        patches = pair_patches(points, head.poses) if ranker.reads_patches else None
        cameras = np.zeros((0, 3)) if viewpoints is None else viewpoints
        chance = ranker.probability(pair_features(points, head.poses, head.widths, head.quality, cameras), patches)
        order = np.argsort(-chance, kind="stable")
        limit = self.selection.max_balance_offset
        if limit is not None:
            off_balance = balance_offsets(head.poses[order], points.mean(axis=0)) > limit
            order = order[np.argsort(off_balance, kind="stable")]
        ranked = np.minimum.accumulate(chance[order])
        rest = np.arange(len(head), len(candidates))
        quality = np.concatenate([ranked, np.minimum(candidates.quality[rest], ranked.min(initial=1.0))])
        picked = candidates[np.concatenate([order, rest])]
        return GraspCandidates(picked.poses, picked.widths, quality, picked.source)

    @torch.no_grad()
    def predict_arrays(self, points: np.ndarray) -> Prediction:
        """Predict on one (N, 3) cloud [m] in any frame; results in that frame.

        With anchored heads the pairs are `predict_candidates`' and the singles every
        anchor's proposal.
        """
        if self.anchored:
            return self._anchored_arrays(points)
        cloud, yaw = self._canonical(points)
        turns = [yaw_rotation(yaw + 2.0 * np.pi * k / self.views) for k in range(self.views)]
        x = torch.as_tensor(np.stack([cloud.points @ R for R in turns]), dtype=torch.float32, device=self.device)
        out = self.model(x, torch.full((self.views,), cloud.scale, dtype=torch.float32, device=self.device))
        views = [self._view(out, k, (R, cloud.centre, cloud.scale)) for k, R in enumerate(turns)]
        pooled = Prediction(*(np.concatenate(field) for field in zip(*views)))
        order = np.argsort(-pooled.quality, kind="stable")
        return pooled._replace(
            pair_poses=pooled.pair_poses[order], pair_widths=pooled.pair_widths[order], quality=pooled.quality[order]
        )

    def _anchored_arrays(self, points: np.ndarray) -> Prediction:
        pairs = self._anchored_candidates(points, None, None, None)
        cloud, yaw = self._canonical(points)
        R = yaw_rotation(yaw)
        x = torch.as_tensor((cloud.points @ R)[None], dtype=torch.float32, device=self.device)
        out = self.model(x, torch.full((1,), cloud.scale, dtype=torch.float32, device=self.device))
        singles = self._poses(out["single_rotation"][0], out["single_translation"][0], R, cloud.centre, cloud.scale)
        return Prediction(pairs.poses, pairs.widths, pairs.quality, singles, self._widths(out["single_width"][0]))

    def _view(self, out: dict[str, torch.Tensor], k: int, frame: tuple) -> Prediction:
        """Batch element k of the network's output in the caller's frame, unsorted."""
        return Prediction(
            pair_poses=self._poses(out["pair_rotation"][k], out["pair_translation"][k], *frame),
            pair_widths=self._widths(out["pair_width"][k]),
            quality=out["pair_quality"][k].double().cpu().numpy(),
            single_poses=self._poses(out["single_rotation"][k], out["single_translation"][k], *frame),
            single_widths=self._widths(out["single_width"][k]),
        )

    def predict(
        self, points: np.ndarray, top_k: int | None = None, viewpoints: np.ndarray | None = None
    ) -> list[BimanualGrasp]:
        """Bimanual grasps for an (N, 3) cloud, best predicted quality first.

        Args:
            points: (N, 3) object points [m] in the caller's frame (e.g. world).
            top_k: keep only the best k (None: all the network ranks).
            viewpoints: (C, 3) [m] the cameras' positions in that frame (`predict_candidates`).
        Returns:
            `BimanualGrasp`s with poses T_frame_grasp in the caller's frame.
        """
        if top_k is not None and top_k < 1:
            raise InvalidCloudError(f"top_k must be a positive number of pairs or None, got {top_k}")
        return self.predict_candidates(points, top_k, viewpoints=viewpoints).to_pairs()

    @staticmethod
    def _poses(
        rotation: torch.Tensor,
        translation: torch.Tensor,
        R_caller_canonical: np.ndarray,
        centre: np.ndarray,
        scale: float,
    ) -> np.ndarray:
        """Canonical-frame rotations (..., 3, 3) and normalised translations (..., 3) ->
        T_caller_grasp (..., 4, 4)."""
        R = R_caller_canonical @ orthonormalize(rotation.double().cpu().numpy())
        return pose(R, (translation.double().cpu().numpy() * scale) @ R_caller_canonical.T + centre)

    @staticmethod
    def _widths(width: torch.Tensor) -> np.ndarray:
        return np.clip(width.double().cpu().numpy(), 0.0, gripper.MAX_OPENING)


def default_checkpoint_path() -> Path:
    """The shipped checkpoint inside the package (grasping/checkpoints/)."""
    return Path(str(resources.files("grasping.checkpoints").joinpath(DEFAULT_CHECKPOINT)))


def load_model(path: str | Path | None = None, device: str = "cpu", seed: int = 0, views: int = 1) -> GraspPredictor:
    """A `GraspPredictor` from a checkpoint: the shipped `small` one by default."""
    path = default_checkpoint_path() if path is None else Path(path)
    if not path.is_file():
        raise CheckpointError(
            f"checkpoint {str(path)!r} does not exist"
            + (
                " (the shipped weights are missing; train them: see grasping/checkpoints/TRAINING.md)"
                if path.name == DEFAULT_CHECKPOINT
                else ""
            )
        )
    loaded = load_checkpoint(path, device)
    meta = {k: v for k, v in loaded.data.items() if k not in ("model", "optimizer")}
    return GraspPredictor(loaded.model, device, seed, meta, views=views, ranker=companion_ranker(path))
