"""Checkpoint files: model weights plus everything needed to rebuild and resume.

A checkpoint is a `torch.save`d dict:
    format: "bigraspformer-checkpoint/1"
    model: state dict (no DDP "module." prefix)
    model_config: `ModelConfig.to_dict()`
    preset: preset name it was built from (informational)
    normalization: `grasping.model.normalization.NORMALIZATION` + n_points
    optimizer: optimiser state dict or None
    step, epoch: training progress
    train_config: dict, history: list of validation records, val: last validation
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, NamedTuple

import torch

from grasping.errors import CheckpointError
from grasping.model.bigraspformer import BiGraspFormer
from grasping.model.normalization import NORMALIZATION
from grasping.model.presets import ModelConfig

FORMAT = "bigraspformer-checkpoint/1"


class LoadedCheckpoint(NamedTuple):
    model: BiGraspFormer
    config: ModelConfig
    data: dict[str, Any]


def save_checkpoint(
    path: str | Path,
    model: BiGraspFormer,
    preset: str,
    optimizer: torch.optim.Optimizer | None = None,
    step: int = 0,
    epoch: int = 0,
    **extra: Any,
) -> None:
    """Write atomically (temporary file then rename), so a crash never leaves half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = {
        "format": FORMAT,
        "model": model.state_dict(),
        "model_config": model.config.to_dict(),
        "preset": preset,
        "normalization": {**NORMALIZATION, "n_points": model.config.n_points},
        "optimizer": None if optimizer is None else optimizer.state_dict(),
        "step": step,
        "epoch": epoch,
        **extra,
    }
    tmp = path.with_name(path.name + ".tmp")
    torch.save(data, tmp)
    os.replace(tmp, path)


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> LoadedCheckpoint:
    """Rebuild the model of a checkpoint, weights loaded, on `device`."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    try:
        data = torch.load(path, map_location=device, weights_only=False)
    except Exception as error:  # torch raises many types for a corrupt file
        raise CheckpointError(f"checkpoint {str(path)!r} cannot be read: {error}") from error
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{str(path)!r} is not a BiGraspFormer checkpoint (expected format {FORMAT!r})")
    config = ModelConfig.from_dict(data["model_config"])
    model = BiGraspFormer(config)
    state = {k.removeprefix("module."): v for k, v in data["model"].items()}
    try:
        model.load_state_dict(state)
    except RuntimeError as error:
        raise CheckpointError(f"checkpoint {str(path)!r} does not fit its model config: {error}") from error
    return LoadedCheckpoint(model.to(device), config, data)
