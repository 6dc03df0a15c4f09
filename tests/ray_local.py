"""A local Ray instance of 2 CPUs for the tests that schedule work on Ray (skipped without Ray)."""

from __future__ import annotations

import signal

import pytest

RAY_MISSING = "Ray is not installed (the optional extra: pip install '.[ray]')"
RAY_CPUS = 2


@pytest.fixture(scope="module")
def local_ray():
    """`ray`, joined to a local instance of `RAY_CPUS` CPUs for one test module.

    Shut down after the module, with the signal handlers `ray.init` replaces put back:
    the other tests fork processes and check the handlers.
    """
    ray = pytest.importorskip("ray", reason=RAY_MISSING)
    if ray.is_initialized():
        yield ray
        return
    handlers = {number: signal.getsignal(number) for number in (signal.SIGINT, signal.SIGTERM)}
    # worker_niceness 0: Ray's default (15) starves the workers on a machine shared with other jobs.
    ray.init(num_cpus=RAY_CPUS, include_dashboard=False, _system_config={"worker_niceness": 0})
    try:
        yield ray
    finally:
        ray.shutdown()
        for number, handler in handlers.items():
            signal.signal(number, handler)
