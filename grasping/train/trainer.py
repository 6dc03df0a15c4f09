"""The training loop: time- or step-budgeted, validated, checkpointed, resumable, DDP-ready.

One step: augmented batch -> BiGraspFormer -> metric-frame outputs -> pair targets
(the Bimanual Pair Matcher on the proposer's detached grasps, or the annotated pairs
during warm-up) -> Hungarian matching -> losses -> AdamW. Under torchrun every rank
trains on its share of the objects (DistributedSampler) and rank 0 validates, logs and
writes checkpoints.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import NamedTuple

import torch
from torch.nn.parallel import DistributedDataParallel
from torch.utils.data import DataLoader, DistributedSampler, RandomSampler

from grasping.losses import GraspCriterion, GraspTargets
from grasping.model import BiGraspFormer, ModelConfig, build_model, get_preset, to_metric
from grasping.model.checkpoint import load_checkpoint, save_checkpoint
from grasping.train.augmentation import NO_AUGMENTATION, AugmentationConfig
from grasping.train.distributed import (
    any_rank,
    cleanup_distributed,
    mean_over_ranks,
    setup_distributed,
)
from grasping.train.pair_targets import MatcherFactory, PairTargetSource
from grasping.train.training_object import TrainingObject
from grasping.train.training_set import GraspTrainingSet, collate


@dataclass(frozen=True)
class TrainConfig:
    """Training settings (CLI flags map onto these).

    minutes / max_steps: the budget, whichever ends first (None: unlimited).
    val_every: validate and write the checkpoint every this many steps.
    bpm_warmup_steps, min_bpm_pairs: see `grasping.train.pair_targets`.
    """

    preset: str = "small"
    batch_size: int = 8
    lr: float = 5e-4
    weight_decay: float = 1e-4
    minutes: float | None = 30.0
    max_steps: int | None = None
    val_every: int = 100
    log_every: int = 10
    n_target_singles: int = 128
    n_target_pairs: int = 128
    bpm: bool = True
    bpm_warmup_steps: int = 300
    min_bpm_pairs: int = 8
    grad_clip: float = 1.0
    seed: int = 0
    augmentation: AugmentationConfig = field(default_factory=AugmentationConfig)


class TrainResult(NamedTuple):
    steps: int
    seconds: float
    train: dict[str, float]
    val: dict[str, float]
    history: list[dict]
    checkpoint: str


def _seconds_left(start: float, minutes: float | None) -> float:
    return math.inf if minutes is None else minutes * 60.0 - (time.monotonic() - start)


def _targets(batch: dict, pairs, device: torch.device) -> list[GraspTargets]:
    return [
        GraspTargets(s.to(device), p.to(device), q.to(device))
        for s, p, q in zip(batch["single_cp"], pairs.pair_cp, pairs.pair_quality)
    ]


def run_step(
    model: torch.nn.Module,
    batch: dict,
    criterion: GraspCriterion,
    pair_source: PairTargetSource,
    step: int,
    device: torch.device,
) -> tuple[dict[str, torch.Tensor], dict[str, float]]:
    """Forward + losses for one batch; returns the losses and pair-target statistics."""
    points = batch["points"].to(device)
    scale = batch["scale"].to(device)
    outputs = to_metric(model(points, scale), scale)
    pairs = pair_source(step, batch, outputs)
    losses = criterion(outputs, _targets(batch, pairs, device))
    stats = {"bpm_samples": pairs.from_matcher / len(batch["index"])}
    if not math.isnan(pairs.valid_fraction):
        stats["bpm_valid"] = pairs.valid_fraction
    return losses, stats


@torch.no_grad()
def evaluate(
    model: torch.nn.Module,
    loader: DataLoader,
    criterion: GraspCriterion,
    pair_source: PairTargetSource,
    step: int,
    device: torch.device,
) -> dict[str, float]:
    """Mean losses over a loader (eval mode; pair targets as at this training step)."""
    model.eval()
    totals: dict[str, float] = {}
    count = 0
    for batch in loader:
        losses, stats = run_step(model, batch, criterion, pair_source, step, device)
        n = len(batch["index"])
        for k, v in {**{k: float(v) for k, v in losses.items()}, **stats}.items():
            totals[k] = totals.get(k, 0.0) + v * n
        count += n
    model.train()
    return {k: v / max(count, 1) for k, v in totals.items()}


def _format(values: dict[str, float]) -> str:
    return " ".join(f"{k}={v:.4f}" for k, v in sorted(values.items()))


class _Log:
    def __init__(self, path: Path | None, enabled: bool):
        self.file = open(path, "a") if (path is not None and enabled) else None

    def __call__(self, line: str) -> None:
        if self.file is not None:
            self.file.write(line + "\n")
            self.file.flush()

    def close(self) -> None:
        if self.file is not None:
            self.file.close()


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
) -> TrainResult:
    """Train BiGraspFormer and write checkpoints to `out`.

    Args:
        train_objects, val_objects: the splits (val may be empty: no validation loss).
        config: `TrainConfig`.
        out: checkpoint path, rewritten at every validation and at the end.
        resume: a checkpoint to continue from (model, optimiser, step).
        log_path: text log, appended to (rank 0 only).
        progress: show a tqdm bar on stderr.
        model_config: overrides the preset's sizes (tests use tiny models).
        matcher_factory: builds the Bimanual Pair Matcher per object (default: H3's).
        device: "cpu" / "cuda"; default: CUDA when available.
    """
    from tqdm import tqdm

    ctx = setup_distributed(device)
    torch.manual_seed(config.seed + ctx.rank)
    log = _Log(Path(log_path) if log_path else None, ctx.is_main)
    try:
        resumed = load_checkpoint(resume, ctx.device) if resume else None
        if resumed is not None:
            model: BiGraspFormer = resumed.model
        else:
            model = build_model(model_config or get_preset(config.preset)).to(ctx.device)
        n_points = model.config.n_points
        optimizer = torch.optim.AdamW(model.parameters(), lr=config.lr, weight_decay=config.weight_decay)
        step, epoch, history = 0, 0, []
        if resumed is not None:
            if resumed.data.get("optimizer") is not None:
                optimizer.load_state_dict(resumed.data["optimizer"])
                for group in optimizer.param_groups:  # this run's --lr wins: a resume can anneal
                    group["lr"] = config.lr
            step, epoch = int(resumed.data["step"]), int(resumed.data["epoch"])
            history = list(resumed.data.get("history", []))
        net = DistributedDataParallel(model) if ctx.enabled else model

        train_set = GraspTrainingSet(
            train_objects, n_points, config.n_target_singles, config.n_target_pairs, config.augmentation, config.seed
        )
        val_set = GraspTrainingSet(
            val_objects, n_points, config.n_target_singles, config.n_target_pairs, NO_AUGMENTATION, config.seed + 1
        )
        if ctx.enabled:
            sampler = DistributedSampler(train_set, ctx.world_size, ctx.rank, shuffle=True, seed=config.seed)
        else:
            # seeded by the epoch too, so that a resumed run does not replay epoch 0's order
            sampler = RandomSampler(train_set, generator=torch.Generator().manual_seed(config.seed * 1000 + epoch))
        batch_size = min(config.batch_size, max(len(train_set) // ctx.world_size, 1))
        loader = DataLoader(train_set, batch_size=batch_size, sampler=sampler, collate_fn=collate, drop_last=True)
        val_loader = DataLoader(val_set, batch_size=config.batch_size, shuffle=False, collate_fn=collate)
        criterion = GraspCriterion()
        train_pairs = PairTargetSource(
            train_objects, config.bpm, config.bpm_warmup_steps, config.min_bpm_pairs, matcher_factory
        )
        val_pairs = PairTargetSource(val_objects, config.bpm, config.bpm_warmup_steps, config.min_bpm_pairs, matcher_factory)

        preset_name = resumed.data.get("preset", config.preset) if resumed else config.preset
        meta = {"train_config": _config_dict(config), "n_train": len(train_objects), "n_val": len(val_objects)}
        if ctx.is_main:
            log(
                f"# start {time.strftime('%Y-%m-%dT%H:%M:%S')} preset={preset_name} step={step} "
                f"world_size={ctx.world_size} device={ctx.device} train={len(train_objects)} val={len(val_objects)} "
                f"params={sum(p.numel() for p in model.parameters())} config={json.dumps(_config_dict(config))}"
            )

        start = time.monotonic()
        start_step = step
        total = config.max_steps if config.max_steps is not None else None
        bar = tqdm(
            total=(total - step) if total is not None else int(config.minutes * 60) if config.minutes else None,
            unit="step" if total is not None else "s",
            disable=not (progress and ctx.is_main),
            file=sys.stderr,
            dynamic_ncols=True,
        )
        running: dict[str, float] = {}
        last_train: dict[str, float] = {}
        val: dict[str, float] = {}
        done = False
        model.train()
        while not done:
            if ctx.enabled:
                sampler.set_epoch(epoch)
            train_set.set_epoch(epoch)
            for batch in loader:
                losses, stats = run_step(net, batch, criterion, train_pairs, step, ctx.device)
                optimizer.zero_grad(set_to_none=True)
                losses["total"].backward()
                if config.grad_clip:
                    torch.nn.utils.clip_grad_norm_(model.parameters(), config.grad_clip)
                optimizer.step()
                step += 1
                for k, v in {**{k: float(v.detach()) for k, v in losses.items()}, **stats}.items():
                    running[k] = running.get(k, 0.0) + v
                running["_n"] = running.get("_n", 0.0) + 1

                if step % config.log_every == 0:
                    n = running.pop("_n")
                    last_train = mean_over_ranks({k: v / n for k, v in running.items()}, ctx)
                    running = {}
                    if ctx.is_main:
                        elapsed = time.monotonic() - start
                        log(f"step {step} t={elapsed:.0f}s train {_format(last_train)}")
                        bar.set_postfix(loss=f"{last_train['total']:.4f}", step=step)
                if total is not None:
                    bar.update(1)
                else:
                    bar.n = min(int(time.monotonic() - start), bar.total or 0)
                    bar.refresh()

                out_of_budget = (config.max_steps is not None and step >= config.max_steps) or _seconds_left(
                    start, config.minutes
                ) <= 0
                done = any_rank(out_of_budget, ctx)
                if done and running:
                    n = running.pop("_n")
                    last_train = mean_over_ranks({k: v / n for k, v in running.items()}, ctx)
                if step % config.val_every == 0 or done:
                    if ctx.is_main:
                        val = evaluate(model, val_loader, criterion, val_pairs, step, ctx.device) if len(val_set) else {}
                        record = {"step": step, "seconds": round(time.monotonic() - start, 1), "train": last_train, "val": val}
                        history.append(record)
                        log(f"val step {step} {_format(val)}")
                        save_checkpoint(
                            out, model, preset_name, optimizer, step, epoch, history=history, val=val, **meta
                        )
                    if ctx.enabled:
                        torch.distributed.barrier()
                if done:
                    break
            epoch += 1
        bar.close()
        seconds = time.monotonic() - start
        if ctx.is_main:
            log(f"# end step={step} steps_this_run={step - start_step} seconds={seconds:.0f} val {_format(val)}")
        return TrainResult(step, seconds, last_train, val, history, str(out))
    finally:
        log.close()
        cleanup_distributed(ctx)


def _config_dict(config: TrainConfig) -> dict:
    d = asdict(config)
    d["augmentation"] = asdict(config.augmentation)
    return d
