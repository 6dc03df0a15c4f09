"""Training under torchrun: 2 processes on gloo end with identical weights."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import torch

from grasping.model.checkpoint import load_checkpoint
from tests.grasping.ddp_run import STEPS

ROOT = Path(__file__).resolve().parents[2]


def test_two_gloo_ranks_hold_identical_weights_after_training(tmp_path):
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
        "OMP_NUM_THREADS": "1",
    }
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
               "-m", "tests.grasping.ddp_run", str(tmp_path)]  # fmt: skip
    done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    ranks = [torch.load(tmp_path / f"rank_{r}.pt", weights_only=True) for r in (0, 1)]
    assert [r["steps"] for r in ranks] == [STEPS, STEPS]
    parameters = ranks[0]["parameters"]
    # Each rank built its own weights (seeded by its rank); DDP starts both from rank 0's,
    # and the averaged gradients keep them equal: identical to the bit after the steps.
    assert any(not torch.equal(ranks[0]["initial"][k], ranks[1]["initial"][k]) for k in parameters)
    for k in parameters:
        assert torch.equal(ranks[0]["final"][k], ranks[1]["final"][k]), k
    assert any(not torch.equal(ranks[0]["initial"][k], ranks[0]["final"][k]) for k in parameters)  # it trained
    # Batch-norm statistics: DDP hands every rank rank 0's at each forward pass, so after the
    # last pass each rank holds its own batch's update; the checkpoint (rank 0) has rank 0's.
    saved = load_checkpoint(tmp_path / "ddp.pt").model.state_dict()
    for k, value in ranks[0]["final"].items():
        assert torch.equal(saved[k], value), k
