"""A benchmark run: methods x objects x conditions, in simulated trials on the table.

For every object: one observed cloud (`observation.observe`, at a seeded table pose);
every method proposes up to `n_pairs` ranked pairs from it (`methods`); the sampled ranks
(`ranks.sample_ranks` of `n_pairs`, the same for everyone) are tried in
`sim_cell.grasp_trial` with the object on the table at that pose, a rank a method left
empty counting as a failure; and the trials are scored (`scoring.score`) into one
`EvalRecord` per (object, method, condition), appended to the resumable JSONL file.

The work is cut into units (`EvalUnit`), each computed by one function (`UnitRunner`),
in this process (`run_here`) or as Ray tasks (`ray_executor`, `cell eval --ray`).
"""

from __future__ import annotations

import hashlib
import json
import time
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple, cast

import numpy as np

from cell.errors import EvaluationError
from cell.evaluation.methods import GroundTruth, Method, MethodContext, build_methods
from cell.evaluation.objects import ObjectFactory
from cell.evaluation.observation import observe
from cell.evaluation.ranks import DEFAULT_MAX_TRIALS, sample_ranks
from cell.evaluation.records import EvalRecord, append_record, read_records
from cell.evaluation.scoring import score
from grasping.candidates import GraspCandidates
from grasping.errors import GraspingError
from robots.cell_config import CellConfig, load_cell_config
from sim_cell.diversity import surface_points
from sim_cell.errors import SimCellError
from sim_cell.grasp_trial import CONDITIONS, LABEL_PARAMS, Condition, TrialParams, TrialRunner
from sim_cell.ray_runtime import TaskOutcome

PROTOCOL = "table-v3"
"""The trial protocol's version (object on the table, observed cloud for all, 512 ranks for all;
v3: fingers that have not touched at `close_time` close on until they do, `TrialParams.closing_time`).
It is part of the settings key, so records of an older protocol are never resumed."""
EVAL_PARAMS = LABEL_PARAMS
"""`cell eval`'s trial parameters: the full protocol shortened to fit the 30-minute budget
(`sim_cell.grasp_trial.LABEL_PARAMS`, the dataset's physics labels use the same)."""


@dataclass(frozen=True)
class EvalSettings:
    """Everything that decides a record's numbers (its hash marks resumable lines).

    cloud_points: points of the observed cloud (the cell's registration gives 2048).
    """

    n_pairs: int = 512
    max_trials: int = DEFAULT_MAX_TRIALS
    n_single: int = 256
    seed: int = 0
    diversity_points: int = 2048
    cloud_points: int = 2048
    params: dict = field(default_factory=dict)  # overrides of EVAL_PARAMS' fields
    protocol: str = PROTOCOL

    def key(self) -> str:
        return hashlib.sha1(json.dumps(asdict(self), sort_keys=True, default=str).encode()).hexdigest()[:12]


@dataclass
class RunCost:
    """What a run cost besides this process's own time: its trial workers' CPU time [s]."""

    worker_cpu_seconds: float = 0.0


def object_seed(label: str, seed: int) -> int:
    """The seed of one object's pose, camera noise and sampling: from its label, not its place in the list."""
    return int(np.random.SeedSequence([int(seed), zlib.crc32(label.encode())]).generate_state(1)[0])


def _check(methods: Sequence[str], conditions: Sequence[str], settings: EvalSettings) -> None:
    bad = [c for c in conditions if c not in CONDITIONS]
    if bad or not conditions:
        raise EvaluationError(f"unknown conditions {bad}. Available conditions: {list(CONDITIONS)}")
    if settings.n_pairs < 1:
        raise EvaluationError(f"--pairs {settings.n_pairs} must be at least 1")
    if settings.cloud_points < 16:
        raise EvaluationError(f"cloud_points {settings.cloud_points} must be at least 16")


class MethodWork(NamedTuple):
    """One method's records to compute for an object: its pending conditions, the records' settings.

    settings_key: `EvalSettings.key()`, + the weights' fingerprint for the network.
    """

    method: str
    conditions: tuple[str, ...]
    settings_key: str


class EvalUnit(NamedTuple):
    """Records to compute: object `index` of the run (`factory`, `label`), for some of its methods.

    A local run makes one unit per (object, method), its records written as each method
    ends; a Ray run one per object with all its methods, so that each task builds and
    observes its object once and the methods share their sampling (`MethodContext.shared`),
    as they do in a local run.
    """

    index: int  # type: ignore[assignment]  # the field shadows tuple.index, which nothing here calls
    label: str
    factory: ObjectFactory
    work: tuple[MethodWork, ...]


class UnitOutput(NamedTuple):
    """A unit's records; if the simulator cannot take its object, why (`skipped`; the records
    of the methods before are kept); and the CPU time [s] the unit took in its process."""

    records: list[EvalRecord]
    skipped: str
    cpu_seconds: float


EvalExecutor = Callable[[Sequence[EvalUnit], Callable[[EvalUnit], UnitOutput]], Iterator[TaskOutcome]]
"""Runs `run_unit(unit)` for every unit and yields each outcome, in any order: `run_here`,
or `cell.evaluation.ray_executor.RayEvalExecutor`."""


def run_here(units: Sequence[EvalUnit], run_unit: Callable[[EvalUnit], UnitOutput]) -> Iterator[TaskOutcome]:
    """The local executor: the units one after the other in this process (trials in its pool)."""
    for unit in units:
        yield TaskOutcome(unit, run_unit(unit), "")


class UnitRunner:
    """The records of one unit (`__call__`), the same wherever it runs.

    It keeps the last object's `_ObjectJob`, so a local run, going object by object, builds
    and observes each object once for all its methods. Sent to a Ray worker it travels with
    the method adapters (the loaded network too) but without the trial pool and the job:
    there a unit (one object, all its methods) observes its object and runs its trials in
    the worker's process.
    """

    def __init__(
        self,
        methods: Sequence[Method],
        settings: EvalSettings,
        cell_config: CellConfig,
        trials: TrialRunner | None = None,
    ) -> None:
        self.methods = {method.name: method for method in methods}
        self.settings = settings
        self.params = replace(EVAL_PARAMS, **settings.params)
        self.cell_config = cell_config
        self.trials = trials  # None: trials in this process (`TrialRunner(1)`), made on first use
        self._job: _ObjectJob | None = None
        self._skipped: dict[str, str] = {}  # label -> why the simulator cannot take the object

    def __getstate__(self) -> dict:
        return {**self.__dict__, "trials": None, "_job": None, "_skipped": {}}

    def __call__(self, unit: EvalUnit) -> UnitOutput:
        cpu0 = time.process_time()
        records: list[EvalRecord] = []
        if unit.label not in self._skipped:
            if self._job is None or self._job.label != unit.label:
                self._job = _ObjectJob(unit.label, unit.factory, self.settings, self.cell_config)
            if self.trials is None:
                self.trials = TrialRunner(1)
            try:
                for method, conditions, settings_key in unit.work:
                    records += self._job.run(self.methods[method], conditions, self.trials, self.params, settings_key)
                return UnitOutput(records, "", time.process_time() - cpu0)
            except SimCellError as error:  # an object the simulator cannot take: skipped, the run goes on
                self._skipped[unit.label] = str(error)  # (the records of the methods before it are kept, as locally)
        return UnitOutput(records, self._skipped[unit.label], time.process_time() - cpu0)


def evaluate(
    object_factories: Sequence[ObjectFactory],
    methods: Sequence[str],
    conditions: Sequence[str],
    settings: EvalSettings = EvalSettings(),
    workers: int = 2,
    out: Path | None = None,
    checkpoint: str | None = None,
    progress: Callable[[str], None] | None = None,
    warn: Callable[[str], None] = lambda message: None,
    predictor: Any = None,
    cost: RunCost | None = None,
    executor: EvalExecutor | None = None,
) -> list[EvalRecord]:
    """Run the benchmark; returns every record (resumed ones included), in object, method, condition order.

    Args:
        object_factories: from `resolve_objects`.
        methods: subset of `METHODS`.
        conditions: subset of ("normal", "disturbance").
        workers: trial processes of a local run.
        out: JSONL file to append each record to (as it arrives) and to resume from.
        checkpoint: BiGraspFormer checkpoint (default: the shipped one).
        predictor: an already loaded `GraspPredictor` to use instead of `checkpoint`.
        progress: called with a label after each (object, method, condition).
        warn: called with a message when a method or an object is left out.
        cost: filled in with the trial workers' (or Ray tasks') CPU time.
        executor: what runs the units (default: `run_here`; `ray_executor.RayEvalExecutor`).

    Raises `EvaluationError` at the end if an executor lost units (their records are
    missing from `out`; the same call again computes just those).
    """
    _check(methods, conditions, settings)
    key = settings.key()
    done = {r.key: r for r in read_records(out)} if out is not None else {}
    cell_config = load_cell_config()
    with TrialRunner(workers if executor is None else 1) as runner:  # workers fork before torch is loaded here
        adapters = build_methods(list(methods), checkpoint, predictor, warn)
        slots: list[tuple[str, str, str, str]] = []  # every record's key, in order
        units: list[EvalUnit] = []
        for index, factory in enumerate(object_factories):
            label = getattr(factory, "label", str(index))
            work: list[MethodWork] = []
            for method in adapters:
                method_key = f"{key}:{method.fingerprint}" if method.fingerprint else key
                slots += [(label, method.name, c, method_key) for c in conditions]
                for c in conditions:
                    if (label, method.name, c, method_key) in done and progress:
                        progress(f"{label} {method.name} {c} (resumed)")
                pending = tuple(c for c in conditions if (label, method.name, c, method_key) not in done)
                if pending:
                    work.append(MethodWork(method.name, pending, method_key))
            if executor is None:
                units += [EvalUnit(index, label, factory, (w,)) for w in work]
            elif work:
                units.append(EvalUnit(index, label, factory, tuple(work)))
        skipped: set[str] = set()
        lost: list[str] = []
        task_cpu_seconds = 0.0
        for unit, output, error in (executor or run_here)(units, UnitRunner(adapters, settings, cell_config, runner)):
            if error:
                lost += [f"{unit.label} {w.method} {'/'.join(w.conditions)}: {error}" for w in unit.work]
                continue
            task_cpu_seconds += output.cpu_seconds if executor is not None else 0.0
            if output.skipped and unit.label not in skipped:
                skipped.add(unit.label)
                warn(f"skipping object {unit.label}: {output.skipped}")
            for record in output.records:
                done[record.key] = record
                if out is not None:
                    append_record(out, record)
                if progress:
                    progress(f"{record.object} {record.method} {record.condition}")
        if cost is not None:
            cost.worker_cpu_seconds = runner.worker_cpu_seconds + task_cpu_seconds
    if lost:
        raise EvaluationError(
            f"{len(lost)} unit(s) lost, their records missing (rerun the same command to compute just those): "
            + "; ".join(lost)
        )
    return [done[k] for k in slots if k in done]


class _ObjectJob:
    """One object of a run: built, observed and given its context once, on first use."""

    def __init__(self, label: str, factory: ObjectFactory, settings: EvalSettings, cell_config: CellConfig) -> None:
        self.label = label
        self.factory = factory
        self.settings = settings
        self.cell_config = cell_config
        self._ready: tuple | None = None

    def _prepare(self) -> tuple:
        if self._ready is None:
            s = self.settings
            obj = self.factory()
            seed = object_seed(self.label, s.seed)
            cloud = observe(obj, seed, self.cell_config, s.cloud_points)
            T = cloud.T_world_object
            truth = GroundTruth(obj.mesh_in_world(T), T[:3, :3] @ obj.com + T[:3, 3])
            context = MethodContext(cloud.normals, s.n_pairs, s.n_single, seed, 0.0, truth, self.cell_config)
            surface = surface_points(obj.mesh, s.diversity_points, seed=s.seed) @ T[:3, :3].T + T[:3, 3]
            self._ready = (obj, cloud, context, surface)
        return self._ready

    def run(
        self, method: Method, conditions: Sequence[str], runner: TrialRunner, params: TrialParams, settings_key: str
    ) -> list[EvalRecord]:
        obj, cloud, context, surface = self._prepare()
        s = self.settings
        context.reused_seconds = 0.0
        t0 = time.perf_counter()
        try:
            candidates = method.propose(cloud.points, context).top(s.n_pairs)
        except GraspingError:  # a cloud too poor to work on: the method proposes nothing
            candidates = GraspCandidates.empty(method.name)
        seconds = time.perf_counter() - t0 + context.reused_seconds
        ranks = sample_ranks(s.n_pairs, s.max_trials)
        tried = candidates[ranks[ranks < len(candidates)]]
        records = []
        for condition in conditions:
            results = runner.run(
                obj, cloud.T_world_object, tried, cast(Condition, condition), params
            )  # checked by _check
            sc = score(candidates, s.n_pairs, ranks, results, surface)
            records.append(
                EvalRecord(
                    self.label, obj.family, method.name, condition, len(candidates), len(ranks), sc.top1, sc.top30,
                    sc.top50, sc.diversity30, sc.diversity50, seconds, cloud.source, sc.reasons, settings_key,
                    s.n_pairs, method.privileged, sc.cube_hits, sc.cube_drops,
                )
            )  # fmt: skip
        return records
