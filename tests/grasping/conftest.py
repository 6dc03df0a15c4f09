"""Shared set-up of the grasping tests."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_torch_thread():
    """Two cores shared by many processes: torch's thread pool only adds contention."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)
