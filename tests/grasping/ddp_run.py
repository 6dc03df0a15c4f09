"""One rank of the DDP test (`test_distributed_training`), started by torchrun.

Trains the tiny anchored model for a few steps on gloo and writes, per rank,
OUT/rank_<r>.pt: the state the rank built (before DDP's start-up broadcast), the state
it holds at the end, and which entries are parameters (the rest: batch-norm statistics). Usage: torchrun --standalone --nproc_per_node 2 -m
tests.grasping.ddp_run OUT
"""

from __future__ import annotations

import os
import sys
from pathlib import Path
from unittest import mock

import torch

from grasping.train import TrainConfig, trainer
from tests.grasping.synthetic_board import dense_board_object
from tests.grasping.test_anchored_training import TINY

STEPS = 3


def main(out: Path) -> None:
    rank = int(os.environ["RANK"])
    build_model = trainer.build_model
    built = []

    def recording_build_model(config):  # the trainer's model, kept to read its weights after the run
        model = build_model(config)
        built.append((model, {k: v.clone() for k, v in model.state_dict().items()}))
        return model

    boards = [dense_board_object(seed) for seed in range(4)]
    config = TrainConfig(batch_size=1, lr=2e-3, minutes=None, max_steps=STEPS, val_every=1000, log_every=1, seed=0)
    with mock.patch.object(trainer, "build_model", recording_build_model):
        result = trainer.train(
            boards, boards[:1], config, out / "ddp.pt", progress=False, model_config=TINY, device="cpu"
        )
    [(model, initial)] = built
    parameters = [name for name, _ in model.named_parameters()]
    state = {"initial": initial, "final": model.state_dict(), "parameters": parameters, "steps": result.steps}
    torch.save(state, out / f"rank_{rank}.pt")


if __name__ == "__main__":
    main(Path(sys.argv[1]))
