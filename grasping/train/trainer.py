"""The training loop: time- or step-budgeted, validated, checkpointed, resumable, DDP-ready.

One step: a batch of augmented objects -> the task's forward pass, targets and losses
(`grasping.train.tasks`: the paper's DETR heads or the anchored heads) -> AdamW. The
learning rate warms up linearly for `warmup_steps`, then is halved whenever the
validation loss has not improved for `lr_patience` validations; with `stop_on_plateau`
the run ends once it would fall below `min_lr` (validation has stopped improving).
Every validation rewrites the checkpoint `out` (model, optimiser, schedule: a resume
continues exactly), and `best_checkpoint_path(out)` whenever the validation loss is the
lowest so far. The schedule keeps which validation objects its losses were measured on
(`validation_set_id`): a resume on other ones (a grown dataset splits again) measures
its best again, since losses on two sets do not compare. Under torchrun every rank
trains on its share of the objects (DistributedSampler) and rank 0 validates, logs and
writes checkpoints.
"""

from __future__ import annotations

import hashlib
import json
import math
import shutil
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np
import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, DistributedSampler, RandomSampler
from tqdm import tqdm

from grasping.errors import GraspingError
from grasping.model import ModelConfig, Network, build_model, get_preset
from grasping.model.checkpoint import load_checkpoint, save_checkpoint, warm_start
from grasping.train.augmentation import AugmentationConfig
from grasping.train.camera_errors import CameraErrorConfig
from grasping.train.distributed import (
    DistributedContext,
    any_rank,
    cleanup_distributed,
    mean_over_ranks,
    setup_distributed,
)
from grasping.train.pair_targets import MatcherFactory
from grasping.train.tasks import AnchoredTask, DetrTask, TrainingTask
from grasping.train.training_object import TrainingObject
from robots.cell_config import load_cell_config


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (CLI flags map onto these).

    minutes / max_steps: the budget, whichever ends first (None: unlimited).
    val_every: validate and write the checkpoint every this many steps.
    warmup_steps, lr_patience, lr_factor, min_lr, stop_on_plateau: the schedule (module doc).
    n_target_singles, n_target_pairs, bpm*, min_bpm_pairs: DETR heads only
    (`grasping.train.pair_targets`). camera_errors, max_partners: anchored heads only.
    train_only: names of the network's top-level modules to train (anchored: "encoder",
    "proposer", "generator"); the others are frozen: no gradients, and in eval mode, so
    the trained ones see the features inference gives them. Empty: train everything.
    """

    preset: str = "small"
    batch_size: int = 8
    lr: float = 5e-4
    weight_decay: float = 1e-4
    minutes: float | None = 30.0
    max_steps: int | None = None
    val_every: int = 100
    log_every: int = 10
    warmup_steps: int = 0
    lr_patience: int | None = None
    lr_factor: float = 0.5
    min_lr: float = 1e-5
    stop_on_plateau: bool = False
    n_target_singles: int = 128
    n_target_pairs: int = 128
    bpm: bool = True
    bpm_warmup_steps: int = 300
    min_bpm_pairs: int = 8
    max_partners: int = 16
    grad_clip: float = 1.0
    seed: int = 0
    train_only: tuple[str, ...] = ()
    augmentation: AugmentationConfig = field(default_factory=AugmentationConfig)
    camera_errors: CameraErrorConfig = field(default_factory=CameraErrorConfig)


class TrainResult(NamedTuple):
    steps: int
    seconds: float
    train: dict[str, float]
    val: dict[str, float]
    history: list[dict]
    checkpoint: str


@dataclass
class Schedule:
    """The learning-rate schedule's state (saved in every checkpoint)."""

    lr: float
    best_val: float = math.inf
    stale_validations: int = 0
    plateaued: bool = False
    val_set: str = ""  # `validation_set_id` of the objects best_val was measured on

    def on_validation_set(self, val_set: str) -> bool:
        """Measure on `val_set` from now on; False (and the best forgotten) if it is not the one
        the best so far was measured on."""
        same = val_set == self.val_set
        if not same:
            self.best_val, self.stale_validations, self.val_set = math.inf, 0, val_set
        return same

    def learning_rate(self, step: int, config: TrainConfig) -> float:
        if config.warmup_steps and step < config.warmup_steps:
            return self.lr * (step + 1) / config.warmup_steps
        return self.lr

    def after_validation(self, val_loss: float, config: TrainConfig) -> bool:
        """Update with a validation loss; True if it is the best so far."""
        if val_loss < self.best_val:
            self.best_val, self.stale_validations = val_loss, 0
            return True
        self.stale_validations += 1
        if config.lr_patience is not None and self.stale_validations >= config.lr_patience:
            self.stale_validations = 0
            if self.lr * config.lr_factor < config.min_lr:
                self.plateaued = True
            else:
                self.lr *= config.lr_factor
        return False


def validation_set_id(val_objects: list[TrainingObject]) -> str:
    """A short hash of the validation objects' names, whatever their order."""
    names = "\n".join(sorted(o.name for o in val_objects))
    return hashlib.sha256(names.encode()).hexdigest()[:16]


def best_checkpoint_path(out: str | Path) -> Path:
    """Where the lowest-validation-loss checkpoint of a run writing `out` goes."""
    out = Path(out)
    return out.with_name(f"{out.stem}_best{out.suffix}")


def _seconds_left(start: float, minutes: float | None) -> float:
    return math.inf if minutes is None else minutes * 60.0 - (time.monotonic() - start)


def default_camera_positions() -> np.ndarray:
    """(C, 3) [m] the default cell's cameras (where the dataset's clouds were seen from)."""
    return load_cell_config().camera_positions()


def make_task(
    model_config: ModelConfig,
    train_objects: list[TrainingObject],
    val_objects: list[TrainingObject],
    config: TrainConfig,
    matcher_factory: MatcherFactory | None = None,
) -> TrainingTask:
    """The task of the network's head (`grasping.train.tasks`)."""
    if model_config.head == "anchored":
        return AnchoredTask(
            train_objects, val_objects, model_config, config.augmentation, config.camera_errors,
            default_camera_positions(), config.seed, config.max_partners,
        )  # fmt: skip
    return DetrTask(
        train_objects, val_objects, model_config, config.n_target_singles, config.n_target_pairs, config.augmentation,
        config.seed, config.bpm, config.bpm_warmup_steps, config.min_bpm_pairs, matcher_factory,
    )  # fmt: skip


def frozen_modules(model: torch.nn.Module, train_only: tuple[str, ...]) -> list[str]:
    """The top-level modules of `model` that `TrainConfig.train_only` freezes."""
    names = [name for name, _ in model.named_children()]
    unknown = sorted(set(train_only) - set(names))
    if unknown:
        raise GraspingError(f"train_only names {unknown}, which this network does not have; its modules: {names}")
    return [name for name in names if train_only and name not in train_only]


def training_mode(model: torch.nn.Module, train_only: tuple[str, ...] = ()) -> None:
    """Put `model` in training mode, its frozen modules (`frozen_modules`) in eval mode
    without gradients."""
    model.train()
    for name in frozen_modules(model, train_only):
        module = model.get_submodule(name)
        module.eval()
        module.requires_grad_(False)


@torch.no_grad()
def evaluate(
    model: torch.nn.Module, task: TrainingTask, step: int, device: torch.device, batch_size: int,
    train_only: tuple[str, ...] = (),
) -> dict[str, float]:  # fmt: skip
    """Mean losses and statistics over the validation set (eval mode)."""
    model.eval()
    task.use(task.val_set)
    loader = DataLoader(task.val_set, batch_size=batch_size, shuffle=False, collate_fn=task.collate)
    totals: dict[str, float] = {}
    count = 0
    for batch in loader:
        losses, stats = task.step(model, batch, step, device)
        n = len(batch["index"])
        for k, v in {**{k: float(v) for k, v in losses.items()}, **stats}.items():
            totals[k] = totals.get(k, 0.0) + v * n
        count += n
    task.use(task.train_set)
    training_mode(model, train_only)
    return {k: v / max(count, 1) for k, v in totals.items()}


def _format(values: dict[str, float]) -> str:
    return " ".join(f"{k}={v:.4f}" for k, v in sorted(values.items()))


class _Log:
    def __init__(self, path: Path | None, enabled: bool):
        self.file = open(path, "a") if (path is not None and enabled) else None  # noqa: SIM115 (open for the whole run, closed by close())

    def __call__(self, line: str) -> None:
        if self.file is not None:
            self.file.write(line + "\n")
            self.file.flush()

    def close(self) -> None:
        if self.file is not None:
            self.file.close()


class _Run(NamedTuple):
    """What a run starts from: a fresh model or a checkpoint's model and progress."""

    model: Network
    preset: str
    step: int
    epoch: int
    history: list[dict]
    optimizer_state: dict | None
    schedule: Schedule


def _start(
    config: TrainConfig, resume: str | Path | None, model_config: ModelConfig | None, ctx: DistributedContext,
    init: str | Path | None = None,
) -> _Run:  # fmt: skip
    if resume is None:
        model = build_model(model_config or get_preset(config.preset))
        if init is not None:
            warm_start(model, init)
        return _Run(model.to(ctx.device), config.preset, 0, 0, [], None, Schedule(config.lr))
    loaded = load_checkpoint(resume, ctx.device)
    data = loaded.data
    saved = data.get("schedule") or {}
    # this run's --lr wins: a resume can anneal
    schedule = Schedule(
        config.lr, float(saved.get("best_val", math.inf)), int(saved.get("stale_validations", 0)),
        val_set=str(saved.get("val_set", "")),
    )  # fmt: skip
    return _Run(
        loaded.model, str(data.get("preset", config.preset)), int(data["step"]), int(data["epoch"]),
        list(data.get("history", [])), data.get("optimizer"), schedule,
    )  # fmt: skip


def _loader(task: TrainingTask, config: TrainConfig, epoch: int, ctx: DistributedContext) -> tuple[DataLoader, object]:
    if ctx.enabled:
        sampler = DistributedSampler(task.train_set, ctx.world_size, ctx.rank, shuffle=True, seed=config.seed)
    else:
        # seeded by the epoch too, so that a resumed run does not replay epoch 0's order
        sampler = RandomSampler(task.train_set, generator=torch.Generator().manual_seed(config.seed * 1000 + epoch))
    batch_size = min(config.batch_size, max(len(task.train_set) // ctx.world_size, 1))
    loader = DataLoader(task.train_set, batch_size=batch_size, sampler=sampler, collate_fn=task.collate, drop_last=True)
    return loader, sampler


def train(
    train_objects: list[TrainingObject],
    val_objects: list[TrainingObject],
    config: TrainConfig,
    out: str | Path,
    resume: str | Path | None = None,
    log_path: str | Path | None = None,
    progress: bool = True,
    model_config: ModelConfig | None = None,
    matcher_factory: MatcherFactory | None = None,
    device: str | None = None,
    init: str | Path | None = None,
) -> TrainResult:
    """Train BiGraspFormer and write checkpoints to `out` (module docstring).

    Args:
        train_objects, val_objects: the splits (val may be empty: no validation loss).
        config: `TrainConfig`.
        out: checkpoint path, rewritten at every validation and at the end.
        resume: a checkpoint to continue from (model, optimiser, step, schedule).
        log_path: text log, appended to (rank 0 only).
        progress: show a tqdm bar on stderr.
        model_config: overrides the preset's sizes (tests use tiny models).
        matcher_factory: DETR heads: builds the Bimanual Pair Matcher per object.
        device: "cpu" / "cuda"; default: CUDA when available.
        init: a checkpoint whose weights start a new run where they fit (`warm_start`);
            unlike `resume`, step, optimiser and schedule start afresh.
    """
    ctx = setup_distributed(device)
    torch.manual_seed(config.seed + ctx.rank)
    log = _Log(Path(log_path) if log_path else None, ctx.is_main)
    try:
        run = _start(config, resume, model_config, ctx, init)
        if not run.schedule.on_validation_set(validation_set_id(val_objects)) and resume is not None:
            log(f"# resumed on other validation objects ({len(val_objects)}): the best so far is measured again")
        task = make_task(run.model.config, train_objects, val_objects, config, matcher_factory)
        return _Loop(run, task, config, Path(out), log, progress, ctx, len(train_objects), len(val_objects))()
    finally:
        log.close()
        cleanup_distributed(ctx)


@dataclass
class _Progress:
    """Where a run is: its step and epoch, the running sums since the last log line (`_n`:
    how many steps), the last logged training losses and the last validation."""

    step: int
    epoch: int
    running: dict[str, float] = field(default_factory=dict)
    last_train: dict[str, float] = field(default_factory=dict)
    val: dict[str, float] = field(default_factory=dict)

    def add(self, values: dict[str, float]) -> None:
        for k, v in values.items():
            self.running[k] = self.running.get(k, 0.0) + v
        self.running["_n"] = self.running.get("_n", 0.0) + 1

    def flush(self, ctx: DistributedContext) -> None:
        """The running sums become `last_train` (means over the steps, and over the ranks)."""
        self.last_train, self.running = _flush(self.running, ctx), {}


class _Loop:
    """One run's loop over epochs and batches (`train`): steps, log lines, validations."""

    def __init__(
        self, run: _Run, task: TrainingTask, config: TrainConfig, out: Path, log: _Log, progress: bool,
        ctx: DistributedContext, n_train: int, n_val: int,
    ) -> None:  # fmt: skip
        self.run, self.task, self.config, self.out, self.log, self.ctx = run, task, config, out, log, ctx
        self.model, self.schedule = run.model, run.schedule
        training_mode(self.model, config.train_only)
        self.trained = [p for p in self.model.parameters() if p.requires_grad]
        self.optimizer = torch.optim.AdamW(self.trained, lr=config.lr, weight_decay=config.weight_decay)
        if run.optimizer_state is not None:
            try:
                self.optimizer.load_state_dict(run.optimizer_state)
            except ValueError as error:  # another set of trained parameters
                raise GraspingError(
                    f"the checkpoint's optimiser state does not fit the parameters this run trains ({error}): "
                    "resume with the --train-only modules of the run that wrote it"
                ) from None
        self.net = DistributedDataParallel(self.model) if ctx.enabled else self.model
        self.meta = {"train_config": _config_dict(config), "n_train": n_train, "n_val": n_val}
        self.progress = progress
        self.p = _Progress(run.step, run.epoch)

    def __call__(self) -> TrainResult:
        run, config, ctx, model = self.run, self.config, self.ctx, self.model
        params = sum(p.numel() for p in model.parameters())
        trained = sum(p.numel() for p in self.trained)
        self.log(
            f"# start {time.strftime('%Y-%m-%dT%H:%M:%S')} preset={run.preset} head={model.config.head} step={run.step} "
            f"world_size={ctx.world_size} device={ctx.device} train={self.meta['n_train']} val={self.meta['n_val']} "
            f"params={params} trained={trained} config={json.dumps(self.meta['train_config'])}"
        )
        self.start = time.monotonic()
        self.bar = tqdm(
            total=(config.max_steps - run.step) if config.max_steps is not None else int(config.minutes * 60) if config.minutes else None,
            unit="step" if config.max_steps is not None else "s", disable=not (self.progress and ctx.is_main),
            file=sys.stderr, dynamic_ncols=True,
        )  # fmt: skip
        training_mode(model, config.train_only)
        done = False
        while not done:
            done = self._epoch()
            self.p.epoch += 1
        self.bar.close()
        seconds = time.monotonic() - self.start
        if ctx.is_main:
            ended = "validation stopped improving" if self.schedule.plateaued else "budget"
            self.log(f"# end step={self.p.step} steps_this_run={self.p.step - run.step} seconds={seconds:.0f} ({ended}) "
                     f"val {_format(self.p.val)}")  # fmt: skip
        return TrainResult(self.p.step, seconds, self.p.last_train, self.p.val, run.history, str(self.out))

    def _epoch(self) -> bool:
        """One pass over the training objects; True when the run is over."""
        p, config, ctx = self.p, self.config, self.ctx
        loader, sampler = _loader(self.task, config, p.epoch, ctx)
        if ctx.enabled:
            sampler.set_epoch(p.epoch)
        self.task.train_set.set_epoch(p.epoch)
        for batch in loader:
            p.add(self._step(batch))
            p.step += 1
            if p.step % config.log_every == 0:
                p.flush(ctx)
                self._log_step()
            _advance(self.bar, config, self.start)
            out_of_budget = (config.max_steps is not None and p.step >= config.max_steps) or _seconds_left(
                self.start, config.minutes
            ) <= 0
            done = any_rank(out_of_budget, ctx) or self.schedule.plateaued
            if done and p.running:
                p.flush(ctx)
            if p.step % config.val_every == 0 or done:
                p.val = _validate_and_save(self.model, self.task, self.optimizer, self.schedule, config, self.out, self.log,
                                           ctx, p.step, p.epoch, self.run.history, p.last_train, self.start,
                                           self.run.preset, self.meta)  # fmt: skip
                done = done or self.schedule.plateaued
            if done:
                return True
        return False

    def _step(self, batch: dict) -> dict[str, float]:
        """One optimiser step on `batch`; its losses and statistics."""
        config = self.config
        for group in self.optimizer.param_groups:
            group["lr"] = self.schedule.learning_rate(self.p.step, config)
        losses, stats = self.task.step(self.net, batch, self.p.step, self.ctx.device)
        self.optimizer.zero_grad(set_to_none=True)
        losses["total"].backward()
        if config.grad_clip:
            torch.nn.utils.clip_grad_norm_(self.trained, config.grad_clip)
        self.optimizer.step()
        return {**{k: float(v.detach()) for k, v in losses.items()}, **stats}

    def _log_step(self) -> None:
        if self.ctx.is_main:
            p = self.p
            lr = self.optimizer.param_groups[0]["lr"]
            self.log(f"step {p.step} t={time.monotonic() - self.start:.0f}s lr={lr:.2e} train {_format(p.last_train)}")
            self.bar.set_postfix(loss=f"{p.last_train['total']:.4f}", step=p.step)


def _flush(running: dict[str, float], ctx: DistributedContext) -> dict[str, float]:
    n = running.pop("_n")
    return mean_over_ranks({k: v / n for k, v in running.items()}, ctx)


def _advance(bar, config: TrainConfig, start: float) -> None:
    if config.max_steps is not None:
        bar.update(1)
    else:
        bar.n = min(int(time.monotonic() - start), bar.total or 0)
        bar.refresh()


def _validate_and_save(
    model: Network, task: TrainingTask, optimizer: torch.optim.Optimizer, schedule: Schedule, config: TrainConfig,
    out: Path, log: _Log, ctx: DistributedContext, step: int, epoch: int, history: list[dict],
    last_train: dict[str, float], start: float, preset: str, meta: dict,
) -> dict[str, float]:  # fmt: skip
    """Validate (rank 0), step the schedule, write the checkpoint(s); rank 0's schedule
    (learning rate, plateau) is then broadcast so that every rank steps alike."""
    val: dict[str, float] = {}
    if ctx.is_main:
        val = evaluate(model, task, step, ctx.device, config.batch_size, config.train_only) if len(task.val_set) else {}
        improved = schedule.after_validation(val["total"], config) if val else False
        record = {
            "step": step,
            "seconds": round(time.monotonic() - start, 1),
            "lr": schedule.lr,
            "train": last_train,
            "val": val,
        }
        history.append(record)
        log(f"val step {step} lr={schedule.lr:.2e}{' best' if improved else ''} {_format(val)}")
        state = {
            "lr": schedule.lr, "best_val": schedule.best_val, "stale_validations": schedule.stale_validations,
            "val_set": schedule.val_set,
        }  # fmt: skip
        save_checkpoint(out, model, preset, optimizer, step, epoch, history=history, val=val, schedule=state, **meta)
        if improved:
            shutil.copyfile(out, best_checkpoint_path(out))
    if ctx.enabled:
        shared = torch.tensor([schedule.lr, float(schedule.plateaued)], dtype=torch.float64, device=ctx.device)
        torch.distributed.broadcast(shared, src=0)
        schedule.lr, schedule.plateaued = float(shared[0]), bool(shared[1] > 0)
    return val


def _config_dict(config: TrainConfig) -> dict:
    d = asdict(config)
    d["augmentation"] = asdict(config.augmentation)
    d["camera_errors"] = asdict(config.camera_errors)
    return d
