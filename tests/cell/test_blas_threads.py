"""numpy's BLAS on one thread in the cell's processes (`cell.blas_threads`), unless the user set it.

Each case runs in a fresh interpreter: the limit is process-wide and must not leak into
the test session.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

from cell.blas_threads import BLAS_THREADS_VARIABLE

REPORT_THREADS = """
import json, os, subprocess, sys
import numpy  # loaded before the limit, as a benchmark script does
import threadpoolctl
{call}
def numpy_blas_threads():
    return [i["num_threads"] for i in threadpoolctl.threadpool_info() if i["user_api"] == "blas"]
child = subprocess.run([sys.executable, "-c", "import numpy, threadpoolctl; print(threadpoolctl.threadpool_info())"],
                       capture_output=True, text=True, check=True).stdout
print(json.dumps({{"here": numpy_blas_threads(), "child_env": os.environ.get("OPENBLAS_NUM_THREADS"),
                   "child_one": "'num_threads': 1" in child and "'num_threads': 2" not in child}}))
"""


def _without_thread_counts() -> dict[str, str]:
    """This environment without the thread counts the cases set or check."""
    return {
        k: v for k, v in os.environ.items() if k not in (BLAS_THREADS_VARIABLE, "MKL_NUM_THREADS", "OMP_NUM_THREADS")
    }


def _run(call: str, **environment: str) -> dict:
    script = REPORT_THREADS.format(call=call)
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         env=_without_thread_counts() | environment, check=True)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_the_limit_holds_numpy_loaded_before_it_and_the_processes_started_after():
    report = _run("from cell.blas_threads import hold_blas_to_one_thread; assert hold_blas_to_one_thread()")
    assert report["here"] and set(report["here"]) == {1}
    assert report["child_env"] == "1"
    assert report["child_one"]


def test_a_thread_count_the_user_set_is_left_as_set():
    report = _run(
        "from cell.blas_threads import hold_blas_to_one_thread; assert not hold_blas_to_one_thread()",
        OPENBLAS_NUM_THREADS="2",
    )
    assert set(report["here"]) == {2}
    assert report["child_env"] == "2"


def test_the_cell_command_applies_it_before_its_commands_run():
    report = _run("from cell.cli import main; assert main(['no-such-command']) == 2")
    assert set(report["here"]) == {1}


def test_torch_keeps_a_thread_per_core():
    count = "import torch; print(torch.get_num_threads())"
    limited = f"from cell.blas_threads import hold_blas_to_one_thread; hold_blas_to_one_thread(); {count}"
    env = _without_thread_counts()
    threads = [subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True).stdout
               for code in (count, limited)]  # fmt: skip
    assert threads[0] == threads[1]
