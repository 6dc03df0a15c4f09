"""Checkpoint files: model weights plus everything needed to rebuild and resume.

A checkpoint is a `torch.save`d dict:
    format: "bigraspformer-checkpoint/1"
    model: state dict (no DDP "module." prefix)
    model_config: `ModelConfig.to_dict()`
    preset: preset name it was built from (informational)
    normalization: `grasping.model.normalization.NORMALIZATION` + n_points
    optimizer: optimiser state dict or None (None in a shipped, inference-only file)
    step, epoch: training progress
    train_config: dict, history: list of validation records, val: last validation

Checkpoints are loaded with `torch.load(weights_only=True)` only: unpickling an
arbitrary object can run code, so a file that holds anything but tensors and plain
values is refused, never executed. To keep every file we write loadable that way, all
metadata (everything but `model` and `optimizer`) must be plain JSON-like values
(None, bool, int, float, str, lists and str-keyed dicts of them) or tensors; tuples are
stored as lists and numpy scalars as Python numbers.
"""

from __future__ import annotations

import os
import pickle
import re
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch

from grasping.errors import CheckpointError
from grasping.model.bigraspformer import Network, build_model
from grasping.model.normalization import NORMALIZATION
from grasping.model.presets import ModelConfig

FORMAT = "bigraspformer-checkpoint/1"
_NOT_METADATA = ("model", "optimizer")  # state dicts, checked by torch's weights-only loader


class LoadedCheckpoint(NamedTuple):
    model: Network
    config: ModelConfig
    data: dict[str, Any]


def plain_metadata(value: Any, where: str = "metadata") -> Any:
    """`value` as plain JSON-like data (lists for tuples, Python numbers for numpy scalars).

    Tensors are kept. Raises `CheckpointError` naming `where` (the key path) for anything
    else: an object of another class would need unpickling code to load.
    """
    if isinstance(value, np.generic) and isinstance(value.item(), (bool, int, float, str)):
        return value.item()
    if value is None or type(value) in (bool, int, float, str) or isinstance(value, torch.Tensor):
        return value  # exact types: a subclass (an enum, a numpy float) would be pickled by class
    if isinstance(value, (list, tuple)):
        return [plain_metadata(item, f"{where}[{i}]") for i, item in enumerate(value)]
    if isinstance(value, dict):
        bad_keys = [key for key in value if not isinstance(key, str)]
        if bad_keys:
            raise CheckpointError(f"checkpoint {where} has a key {bad_keys[0]!r} that is not a str")
        return {key: plain_metadata(item, f"{where}.{key}") for key, item in value.items()}
    raise CheckpointError(
        f"checkpoint {where} is a {type(value).__name__}: metadata must be None, bool, int, float, str, "
        "a list or a str-keyed dict of those, or a tensor"
    )


def save_checkpoint(
    path: str | Path,
    model: Network,
    preset: str,
    optimizer: torch.optim.Optimizer | None = None,
    step: int = 0,
    epoch: int = 0,
    **extra: Any,
) -> None:
    """Write a checkpoint atomically (temporary file then rename), so a crash never leaves half a file.

    optimizer: None writes weights only (what ships); `extra` is more plain metadata
    (`plain_metadata` checks it before anything is written).
    """
    meta = {
        "format": FORMAT,
        "model_config": model.config.to_dict(),
        "preset": preset,
        "normalization": {**NORMALIZATION, "n_points": model.config.n_points},
        "step": step,
        "epoch": epoch,
        **extra,
    }
    meta = {key: plain_metadata(value, key) for key, value in meta.items() if key not in _NOT_METADATA}
    data = {
        **meta,
        "model": model.state_dict(),
        "optimizer": None if optimizer is None else optimizer.state_dict(),
    }
    _write_atomically(Path(path), data)


def export_inference_checkpoint(src: str | Path, dst: str | Path) -> Path:
    """Copy checkpoint `src` to `dst` without its optimiser state: the file to ship.

    The weights are checked to fit their model config first; `dst` is written atomically
    (it may be `src`). Returns `dst`.
    """
    data = dict(load_checkpoint(src).data)
    data["optimizer"] = None
    dst = Path(dst)
    _write_atomically(dst, data)
    return dst


def load_checkpoint(path: str | Path, device: str | torch.device = "cpu") -> LoadedCheckpoint:
    """Rebuild the model of a checkpoint, weights loaded, on `device`.

    Raises `CheckpointError` when the file is missing, unreadable, holds anything that is
    not a tensor or plain value (it is refused unexecuted), or does not fit its config.
    """
    path = Path(path)
    data = _read_weights_only(path, device)
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise CheckpointError(f"{str(path)!r} is not a BiGraspFormer checkpoint (expected format {FORMAT!r})")
    weights = data.get("model")
    if not isinstance(weights, dict) or not all(
        isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in weights.items()
    ):
        raise CheckpointError(f"checkpoint {str(path)!r} has no model state dict (str keys to tensors)")
    if not isinstance(data.get("model_config"), dict):
        raise CheckpointError(f"checkpoint {str(path)!r} has no model_config dict")
    try:
        config = ModelConfig.from_dict(data["model_config"])
    except (TypeError, ValueError) as error:
        raise CheckpointError(f"checkpoint {str(path)!r} has a bad model_config: {error}") from error
    model = build_model(config)
    state = {k.removeprefix("module."): v for k, v in weights.items()}
    try:
        model.load_state_dict(state)
    except RuntimeError as error:
        raise CheckpointError(f"checkpoint {str(path)!r} does not fit its model config: {error}") from error
    return LoadedCheckpoint(model.to(device), config, data)


def _read_weights_only(path: Path, device: str | torch.device) -> Any:
    """`torch.load` that never unpickles code; every failure is a `CheckpointError`."""
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    try:
        return torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as error:
        message = str(error)
        if "weights only" not in message.lower():
            raise CheckpointError(f"checkpoint {str(path)!r} cannot be read: {message}") from error
        found = re.search(r"Unsupported global: GLOBAL ([\w.]+)", message)
        if found:
            raise CheckpointError(
                f"checkpoint {str(path)!r} refused: it refers to the Python object {found.group(1)!r}, not only "
                "tensors and plain values, and loading it could run code. Only weights-only checkpoints are "
                "loaded; re-save the weights with grasping.model.checkpoint.save_checkpoint from a source you trust"
            ) from None
        reason = re.search(r"WeightsUnpickler error:\s*([^\n]+)", message)
        raise CheckpointError(
            f"checkpoint {str(path)!r} cannot be read: not a torch checkpoint, or a damaged one"
            + (f" ({reason.group(1).strip()})" if reason else "")
        ) from None
    except Exception as error:  # torch raises many types for a corrupt file
        raise CheckpointError(f"checkpoint {str(path)!r} cannot be read: {error}") from error


def _write_atomically(path: Path, data: dict[str, Any]) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    torch.save(data, tmp)
    os.replace(tmp, path)


class WarmStart(NamedTuple):
    """What `warm_start` copied: tensors whole, tensors in part (a grown layer), none."""

    copied: int
    partial: int
    skipped: list[str]


def warm_start(model: Network, path: str | Path) -> WarmStart:
    """Copy a checkpoint's weights into `model` where they fit (a new training run that
    starts from an older network, e.g. one whose pair head has since gained an output).

    A tensor of the same shape is copied whole; one of the same rank that is no larger
    along any axis fills the leading block (the old outputs of a grown layer); the rest
    keep their fresh initialisation.
    """
    source = _read_weights_only(Path(path), "cpu")
    weights = source.get("model") if isinstance(source, dict) else None
    if not isinstance(weights, dict):
        raise CheckpointError(f"checkpoint {str(path)!r} has no model state dict to start from")
    weights = {k.removeprefix("module."): v for k, v in weights.items()}
    copied, partial, skipped = 0, 0, []
    with torch.no_grad():
        for name, target in model.state_dict().items():
            value = weights.get(name)
            if not isinstance(value, torch.Tensor) or value.dim() != target.dim():
                skipped.append(name)
            elif value.shape == target.shape:
                target.copy_(value)
                copied += 1
            elif all(a <= b for a, b in zip(value.shape, target.shape)):
                target[tuple(slice(0, n) for n in value.shape)] = value
                partial += 1
            else:
                skipped.append(name)
    return WarmStart(copied, partial, skipped)
