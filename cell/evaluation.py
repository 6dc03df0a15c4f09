"""The grasp benchmark behind `cell eval`: methods x objects x conditions in simulated trials.

For every object and method the method proposes ranked bimanual pairs (up to `n_pairs`,
512 as in the paper); a subset of ranks is tried in `sim_cell.grasp_trial` and scored as
the paper does: the success rate of the top 1%, 30% and 50% of the ranking, the diversity
(`sim_cell.diversity`) of the successful pairs among the top 30% and 50%, and the seconds
the method took to propose its pairs for the object.

Rank sampling (when `max_trials` < the top-50% count): the ranking is cut into three
strata, S1 = top 1%, S2 = the rest of the top 30%, S3 = the rest of the top 50%. S1 is
always tried in full; the remaining budget is split between S2 and S3 in proportion to
their sizes, and within each stratum the tried ranks are evenly spaced (deterministic,
always including the stratum's first rank). The top-30% (top-50%) success rate is the
stratum-size-weighted mean of the strata's observed rates, i.e. an unbiased estimate of
the rate over all its ranks. Diversity is measured on the tried pairs only, so under
sampling it is a lower bound on the full-bucket value (same budget for every method).

Results go, one JSON line per (object, method, condition), to an optional JSONL file
that a later run resumes from: lines with the same settings are not recomputed.
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from cell.errors import EvaluationError
from grasping.grasp import BimanualGrasp
from sim_cell.grasp_trial import TrialParams

METHODS: tuple[str, ...] = ("bigraspformer", "bigraspformer_refined", "analytic", "distance", "approach", "random")
"""`bigraspformer_refined` is the network as the cell deploys it: its pairs snapped onto the
cloud by `grasping.refinement` (pairs it cannot snap are dropped, so it may rank fewer)."""
NETWORK_METHODS: tuple[str, ...] = ("bigraspformer", "bigraspformer_refined")
TOP_SUCCESS = (0.01, 0.30, 0.50)
TOP_DIVERSITY = (0.30, 0.50)
DEFAULT_MAX_TRIALS = 128
TEST_SEED_OFFSET = 1_000_000  # procedural test objects use seeds far from training seeds
MESH_SUFFIXES = (".obj", ".stl", ".ply", ".off", ".glb", ".gltf")
TABLE_CROP_HEIGHT = 0.012  # [m] above the table top: clears the Kinect's depth noise on the table
EVAL_PARAMS = TrialParams(timestep=0.004, lift_height=0.1, lift_speed=0.2, hold_time=0.5)
"""`cell eval`'s trial parameters: the full protocol, shortened to fit the 30-minute budget
(4 ms step, 10 cm lift at 0.2 m/s, 0.5 s hold; 1.4 s simulated instead of 3.4 s).
`benchmarks/bench_trials.py` measures its speed and agreement with `TrialParams()`."""


# -- ranks --------------------------------------------------------------------------------


def bucket_size(n_pairs: int, fraction: float) -> int:
    """Number of ranks in the top `fraction` of `n_pairs` (at least 1 when n_pairs > 0)."""
    if n_pairs <= 0:
        return 0
    return min(n_pairs, max(1, int(round(fraction * n_pairs))))


def _even(lo: int, hi: int, m: int) -> np.ndarray:
    """`m` evenly spaced integers in [lo, hi), starting at lo (all of them if m >= hi - lo)."""
    size = hi - lo
    if size <= 0 or m <= 0:
        return np.zeros(0, dtype=np.int64)
    if m >= size:
        return np.arange(lo, hi, dtype=np.int64)
    return lo + np.floor(np.arange(m) * size / m).astype(np.int64)


def strata(n_pairs: int) -> tuple[tuple[int, int], tuple[int, int], tuple[int, int]]:
    """Rank ranges [lo, hi) of S1 (top 1%), S2 (to 30%), S3 (to 50%)."""
    k1, k30, k50 = (bucket_size(n_pairs, f) for f in TOP_SUCCESS)
    return (0, k1), (k1, max(k1, k30)), (max(k1, k30), max(k1, k30, k50))


def sample_ranks(n_pairs: int, max_trials: int | None = DEFAULT_MAX_TRIALS) -> np.ndarray:
    """The ranks to try (sorted), per the module's stratified rule; all top-50% ranks if
    `max_trials` is None or 0 or at least the top-50% count."""
    (a0, a1), (b0, b1), (c0, c1) = strata(n_pairs)
    if not max_trials or max_trials >= c1:
        return np.arange(c1, dtype=np.int64)
    rest = max(0, int(max_trials) - (a1 - a0))
    size_b, size_c = b1 - b0, c1 - c0
    m_b = int(round(rest * size_b / max(1, size_b + size_c)))
    if rest >= 2 and size_b and size_c:  # every stratum gets at least one trial
        m_b = min(max(m_b, 1), rest - 1)
    m_c = rest - m_b
    return np.concatenate([np.arange(a0, a1), _even(b0, b1, m_b), _even(c0, c1, m_c)]).astype(np.int64)


def success_rates(n_pairs: int, ranks: np.ndarray, success: np.ndarray) -> tuple[float, float, float]:
    """Estimated success [%] of the top 1%, 30%, 50% from trials at `ranks`.

    Each stratum's rate is the mean over its tried ranks; a top-k rate is the mean of the
    strata it contains, weighted by their sizes. NaN where nothing was tried.
    """
    ranks = np.asarray(ranks)
    success = np.asarray(success, dtype=bool)
    rates, sizes = [], []
    for lo, hi in strata(n_pairs):
        tried = (ranks >= lo) & (ranks < hi)
        rates.append(float(success[tried].mean()) if tried.any() else math.nan)
        sizes.append(hi - lo)
    out = []
    for n_strata in (1, 2, 3):
        r = np.array(rates[:n_strata])
        w = np.array(sizes[:n_strata], dtype=np.float64)
        keep = (w > 0) & np.isfinite(r)  # untried strata drop out of the estimate
        out.append(100.0 * float(np.sum(r[keep] * w[keep]) / np.sum(w[keep])) if keep.any() else math.nan)
    return out[0], out[1], out[2]


# -- records ------------------------------------------------------------------------------


@dataclass(frozen=True)
class EvalRecord:
    """One (object, method, condition) result. Success and diversity in [%], time in [s]."""

    object: str
    family: str
    method: str
    condition: str
    n_pairs: int
    n_trials: int
    top1: float
    top30: float
    top50: float
    diversity30: float
    diversity50: float
    seconds: float
    cloud: str  # where the method's input cloud came from
    reasons: dict[str, int] = field(default_factory=dict)
    settings: str = ""  # EvalSettings.key() (+ ":<checkpoint hash>" for the network)

    def to_json(self) -> str:
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, line: str) -> "EvalRecord":
        return cls(**json.loads(line))

    @property
    def key(self) -> tuple[str, str, str, str]:
        return (self.object, self.method, self.condition, self.settings)


def read_records(path: Path) -> list[EvalRecord]:
    """Records of a results JSONL file ([] if it does not exist); unreadable lines are skipped
    (a run killed mid-write leaves at most one)."""
    path = Path(path)
    if not path.exists():
        return []
    records = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if not line:
            continue
        try:
            records.append(EvalRecord.from_json(line))
        except (json.JSONDecodeError, TypeError):
            continue
    return records


def append_record(path: Path, record: EvalRecord) -> None:
    with Path(path).open("a") as f:
        f.write(record.to_json() + "\n")
        f.flush()


@dataclass(frozen=True)
class MethodSummary:
    """Mean over objects of one method under one condition ([%], [s])."""

    method: str
    condition: str
    n_objects: int
    top1: float
    top30: float
    top50: float
    diversity30: float
    diversity50: float
    seconds: float
    n_trials: int
    n_pairs: float = math.nan  # mean ranked pairs a method gave per object


def summarize(records: Sequence[EvalRecord]) -> list[MethodSummary]:
    """Per (condition, method) means over objects, in `METHODS` order then others."""
    groups: dict[tuple[str, str], list[EvalRecord]] = {}
    for r in records:
        groups.setdefault((r.condition, r.method), []).append(r)
    order = {m: i for i, m in enumerate(METHODS)}
    out = []
    for (condition, method), rs in sorted(groups.items(), key=lambda kv: (kv[0][0], order.get(kv[0][1], 99), kv[0][1])):
        def mean(name: str) -> float:
            values = np.array([getattr(r, name) for r in rs], dtype=np.float64)
            values = values[np.isfinite(values)]
            return float(values.mean()) if len(values) else math.nan

        out.append(
            MethodSummary(
                method, condition, len(rs), mean("top1"), mean("top30"), mean("top50"),
                mean("diversity30"), mean("diversity50"), mean("seconds"), int(sum(r.n_trials for r in rs)),
                mean("n_pairs"),
            )
        )  # fmt: skip
    return out


def markdown_table(summaries: Sequence[MethodSummary], note: str = "") -> str:
    """The paper's table, one block per condition, as markdown."""
    lines: list[str] = []
    for condition in sorted({s.condition for s in summaries}):
        lines += [
            f"**{condition}**",
            "",
            "| Method | Top 1% | Top 30% | Top 50% | Div. Top 30% | Div. Top 50% | Time (s) | objects | pairs | trials |",
            "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
        ]
        for s in summaries:
            if s.condition != condition:
                continue
            lines.append(
                f"| {s.method} | {s.top1:.2f} | {s.top30:.2f} | {s.top50:.2f} | {s.diversity30:.2f} | "
                f"{s.diversity50:.2f} | {s.seconds:.3f} | {s.n_objects} | {s.n_pairs:.0f} | {s.n_trials} |"
            )
        lines.append("")
    if note:
        lines.append(note)
    return "\n".join(lines)


# -- objects ------------------------------------------------------------------------------


def resolve_objects(spec: str, seed: int = 0, target_size: float = 0.8) -> list[Callable[[], "object"]]:
    """Object factories for an `--objects` value (built lazily, one at a time).

    spec: a comma-separated list of families (one seeded object each), a count N (N seeded
    procedural test objects cycling through the families), or a folder of mesh files
    (scaled so that their largest extent is `target_size` [m]).
    """
    from sim_cell import objects as sim_objects

    spec = str(spec).strip()
    path = Path(spec)
    if spec.isdigit():
        n = int(spec)
        if n < 1:
            raise EvaluationError(f"--objects {spec!r}: need at least one object")
        families = sim_objects.FAMILIES
        return [
            _factory(families[k % len(families)], TEST_SEED_OFFSET + 1000 * int(seed) + k) for k in range(n)
        ]
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.suffix.lower() in MESH_SUFFIXES)
        if not files:
            raise EvaluationError(f"--objects {spec!r}: the folder holds no mesh files ({', '.join(MESH_SUFFIXES)})")
        files, skipped = sim_objects.readable_mesh_files(path)  # a broken file is skipped, not fatal
        for s in skipped:
            print(f"--objects: skipping {s.path.name}: {s.reason}", file=sys.stderr)
        if not files:
            raise EvaluationError(f"--objects {spec!r}: none of the folder's mesh files can be imported")
        if not np.isfinite(target_size) or target_size <= 0:
            raise EvaluationError(f"--target-size {target_size!r} must be a positive size in [m]")
        return [_mesh_factory(p, target_size) for p in files]
    names = [s.strip() for s in spec.split(",") if s.strip()]
    unknown = [n for n in names if n not in sim_objects.FAMILIES]
    if not names or unknown:
        raise EvaluationError(
            f"--objects {spec!r}: not a count, a folder or a family list; unknown families {unknown}. "
            f"Available families: {list(sim_objects.FAMILIES)}"
        )
    return [_factory(name, TEST_SEED_OFFSET + 1000 * int(seed) + k) for k, name in enumerate(names)]


def _factory(family: str, seed: int) -> Callable[[], "object"]:
    def make() -> "object":
        from sim_cell.objects import make_object

        return make_object(family, seed)

    make.label = f"{family}:{seed}"  # type: ignore[attr-defined]
    return make


def _mesh_factory(path: Path, target_size: float) -> Callable[[], "object"]:
    def make() -> "object":
        from sim_cell.objects import load_mesh_object

        return load_mesh_object(path, target_size)

    make.label = str(path)  # type: ignore[attr-defined]
    return make


# -- proposals ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Proposal:
    """Ranked pairs (object frame) of one method on one object and what they cost."""

    pairs: list[BimanualGrasp]
    seconds: float
    cloud: str


class MethodUnavailable(EvaluationError):
    """A method cannot run here (e.g. no network checkpoint)."""


@dataclass
class ProposalContext:
    """Per-object inputs shared by the methods (computed once, lazily)."""

    obj: "object"
    rng_seed: int
    n_single: int
    _singles: tuple | None = None

    def single_grasps(self) -> tuple["object", float]:
        """The antipodal sampler's grasps on the mesh (object frame, with their contacts) and
        their cost [s]."""
        if self._singles is None:
            from grasping.sampler import sample_antipodal

            t0 = time.perf_counter()
            grasps = sample_antipodal(self.obj.mesh, self.n_single, np.random.default_rng(self.rng_seed))
            self._singles = (grasps, time.perf_counter() - t0)
        return self._singles


def propose_baseline(method: str, context: ProposalContext, n_pairs: int) -> Proposal:
    """Pairs of the antipodal sampler's single grasps by baseline `method`, in the object frame."""
    from grasping.baselines import baseline_pairs
    from sim_cell.diversity import surface_points

    sampled, sample_seconds = context.single_grasps()
    if len(sampled) < 2:
        return Proposal([], sample_seconds, "mesh")
    points = surface_points(context.obj.mesh, 2048, seed=context.rng_seed)
    t0 = time.perf_counter()
    pairs = baseline_pairs(
        method, sampled.grasps, points, np.random.default_rng(context.rng_seed + 1), n_pairs,
        mesh=context.obj.mesh, com=context.obj.com, contacts=sampled.contacts, normals=sampled.normals,
    )  # fmt: skip
    return Proposal(pairs, sample_seconds + time.perf_counter() - t0, "mesh")


def network_cloud(obj: "object", seed: int) -> tuple[np.ndarray, np.ndarray, str]:
    """The network's input: (points (N, 3) world, T_world_object, source).

    The two simulated Kinect views of the object on the table, cropped to the workspace
    and to `TABLE_CROP_HEIGHT` above the table top, 4000 random points at most; if the simulated Kinect is not available, points sampled on the
    mesh surface at the same table pose (source "mesh").
    """
    from robots.cell_config import load_cell_config

    rng = np.random.default_rng(seed)
    config = load_cell_config()
    try:
        from sim_cell.placement import random_table_pose

        T_world_object = random_table_pose(obj, rng)
    except ImportError:
        T_world_object = np.eye(4)
    try:
        from perception.backproject import world_points
        from sim_cell.kinect import render_object_views
    except ImportError:
        from sim_cell.diversity import surface_points

        points = surface_points(obj.mesh, 4000, seed) @ T_world_object[:3, :3].T + T_world_object[:3, 3]
        return points, T_world_object, "mesh"
    frames = render_object_views(obj, T_world_object, config, rng)
    points = np.concatenate([world_points(f) for f in frames])
    keep = config.workspace.contains(points) & (points[:, 2] > TABLE_CROP_HEIGHT)  # table crop
    points = points[keep]
    if len(points) > 4000:
        points = points[rng.choice(len(points), 4000, replace=False)]
    return points, T_world_object, "kinect"


def _checkpoint_fingerprint(checkpoint: str | None) -> str:
    """A short hash of the checkpoint file's bytes, so records of other weights are not resumed."""
    if checkpoint is None:
        from grasping.predictor import default_checkpoint_path

        path = default_checkpoint_path()
    else:
        path = Path(checkpoint)
    return hashlib.sha1(path.read_bytes()).hexdigest()[:10]


class NetworkMethod:
    """BiGraspFormer (`grasping.load_model`), loaded once."""

    def __init__(self, checkpoint: str | None = None, predictor: "object | None" = None) -> None:
        self.fingerprint = "injected"
        if predictor is not None:  # an already loaded `GraspPredictor`
            self.model = predictor
            return
        try:
            from grasping import load_model
        except ImportError as error:
            raise MethodUnavailable(f"bigraspformer: grasping.load_model is not available ({error})") from error
        try:
            self.model = load_model(checkpoint)
        except Exception as error:  # noqa: BLE001 - a missing/broken checkpoint just drops the method
            raise MethodUnavailable(f"bigraspformer: cannot load the checkpoint ({error})") from error
        self.fingerprint = _checkpoint_fingerprint(checkpoint)

    def propose(self, context: ProposalContext, n_pairs: int, refine: bool = False) -> Proposal:
        points, T_world_object, source = network_cloud(context.obj, context.rng_seed + 2)
        t0 = time.perf_counter()
        pairs = self.model.predict(points, top_k=n_pairs)
        if refine:
            from grasping.refinement import refine_pairs

            pairs = refine_pairs(pairs, points)
        seconds = time.perf_counter() - t0
        T_object_world = np.linalg.inv(T_world_object)
        return Proposal([p.transformed(T_object_world) for p in pairs[:n_pairs]], seconds, source)


# -- the run ------------------------------------------------------------------------------


@dataclass(frozen=True)
class EvalSettings:
    """Everything that decides a record's numbers (its hash marks resumable lines)."""

    n_pairs: int = 512
    max_trials: int = DEFAULT_MAX_TRIALS
    n_single: int = 256
    seed: int = 0
    diversity_points: int = 2048
    params: dict = field(default_factory=dict)  # overrides of EVAL_PARAMS' fields

    def key(self) -> str:
        return hashlib.sha1(json.dumps(asdict(self), sort_keys=True, default=str).encode()).hexdigest()[:12]


def score(
    obj: "object",
    proposal: Proposal,
    results: list,
    ranks: np.ndarray,
    settings: EvalSettings,
) -> tuple[float, float, float, float, float, dict[str, int]]:
    """Success and diversity of the tried ranks: (top1, top30, top50, div30, div50, reasons)."""
    from sim_cell.diversity import diversity, surface_points

    n = len(proposal.pairs)
    success = np.array([r.success for r in results], dtype=bool)
    top1, top30, top50 = success_rates(n, ranks, success) if n else (0.0, 0.0, 0.0)
    points = surface_points(obj.mesh, settings.diversity_points, seed=settings.seed)
    divs = []
    for fraction in TOP_DIVERSITY:
        k = bucket_size(n, fraction)
        good = [proposal.pairs[int(r)] for r, ok in zip(ranks, success) if ok and r < k]
        divs.append(diversity(points, good))
    reasons: dict[str, int] = {}
    for r in results:
        reasons[r.reason] = reasons.get(r.reason, 0) + 1
    return top1, top30, top50, divs[0], divs[1], reasons


def evaluate(
    object_factories: Sequence[Callable[[], "object"]],
    methods: Sequence[str],
    conditions: Sequence[str],
    settings: EvalSettings = EvalSettings(),
    workers: int = 2,
    out: Path | None = None,
    checkpoint: str | None = None,
    progress: Callable[[str], None] | None = None,
    warn: Callable[[str], None] = lambda message: None,
    predictor: "object | None" = None,
) -> list[EvalRecord]:
    """Run the benchmark; returns every record (resumed ones included).

    Args:
        object_factories: from `resolve_objects`.
        methods: subset of `METHODS`.
        conditions: subset of ("normal", "disturbance").
        out: JSONL file to append each record to and to resume from.
        checkpoint: BiGraspFormer checkpoint (default: the shipped one).
        predictor: an already loaded `GraspPredictor` to use instead of `checkpoint`.
        progress: called with a label after each (object, method, condition).
        warn: called with a message when a method is dropped.
    """
    from sim_cell.grasp_trial import CONDITIONS, TrialRunner

    unknown = [m for m in methods if m not in METHODS]
    if unknown or not methods:
        raise EvaluationError(f"unknown methods {unknown}. Available methods: {list(METHODS)}")
    bad = [c for c in conditions if c not in CONDITIONS]
    if bad or not conditions:
        raise EvaluationError(f"unknown conditions {bad}. Available conditions: {list(CONDITIONS)}")
    if settings.n_pairs < 1:
        raise EvaluationError(f"--pairs {settings.n_pairs} must be at least 1")
    params = replace(EVAL_PARAMS, **settings.params)
    key = settings.key()
    done = {r.key: r for r in read_records(out)} if out is not None else {}
    records: list[EvalRecord] = []
    network: NetworkMethod | None = None
    methods = list(methods)
    with TrialRunner(workers) as runner:  # workers fork before torch is loaded here
        if any(m in NETWORK_METHODS for m in methods):
            try:
                network = NetworkMethod(checkpoint, predictor)
            except MethodUnavailable as error:
                warn(str(error))
                methods = [m for m in methods if m not in NETWORK_METHODS]
        for index, factory in enumerate(object_factories):
            label = getattr(factory, "label", str(index))
            obj = None
            context = None
            for method in methods:
                method_key = f"{key}:{network.fingerprint}" if method in NETWORK_METHODS else key
                pending = [c for c in conditions if (label, method, c, method_key) not in done]
                for c in conditions:
                    if c not in pending:
                        records.append(done[(label, method, c, method_key)])
                        if progress:
                            progress(f"{label} {method} {c} (resumed)")
                if not pending:
                    continue
                if obj is None:
                    obj = factory()
                    context = ProposalContext(obj, settings.seed * 7919 + index, settings.n_single)
                proposal = network.propose(context, settings.n_pairs, refine=method == "bigraspformer_refined") if (
                    method in NETWORK_METHODS
                ) else (
                    propose_baseline(method, context, settings.n_pairs)
                )  # fmt: skip
                ranks = sample_ranks(len(proposal.pairs), settings.max_trials)
                tried = [proposal.pairs[int(r)] for r in ranks]
                for condition in pending:
                    results = runner.run(obj, tried, condition, params)
                    top1, top30, top50, d30, d50, reasons = score(obj, proposal, results, ranks, settings)
                    record = EvalRecord(
                        label, obj.family, method, condition, len(proposal.pairs), len(results),
                        top1, top30, top50, d30, d50, proposal.seconds, proposal.cloud, reasons, method_key,
                    )  # fmt: skip
                    records.append(record)
                    if out is not None:
                        append_record(out, record)
                    if progress:
                        progress(f"{label} {method} {condition}")
    return records
