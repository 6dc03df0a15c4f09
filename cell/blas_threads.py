"""numpy's BLAS held to one thread in the cell's processes, so that torch has the cores.

The grasp source alternates torch (the network, one intra-op thread per core) with numpy
(the screens, the pair choice, the deployability filter). After each call it parallelises,
OpenBLAS leaves its worker threads spinning for about 2^28 cycles (0.1 s here) on the
same cores, and the next network call runs at half speed: measured on a 2-core machine,
the `small` network took 65 ms alone and 145 ms right after a numpy matrix product.
With one BLAS thread the whole predict stage went 294 -> 156 ms and capture -> validated
plan 1,318 -> 1,024 ms (`benchmarks/bench_cell_latency.py`, medians over its 6 objects).

Only OpenBLAS, numpy's and scipy's BLAS, is held: torch's MKL and OpenMP read
`MKL_NUM_THREADS` and `OMP_NUM_THREADS` for torch's own thread count, which stays one per
core. A count the user has set in `OPENBLAS_NUM_THREADS` is left as set.
"""

from __future__ import annotations

import os

BLAS_THREADS_VARIABLE = "OPENBLAS_NUM_THREADS"


def hold_blas_to_one_thread() -> bool:
    """Make numpy's and scipy's OpenBLAS single-threaded in this process and the processes
    it starts, unless the user chose a thread count. True if the limit was applied.

    Libraries loaded after the call read the environment; those already loaded are set
    through their own API (`threadpoolctl`).
    """
    if BLAS_THREADS_VARIABLE in os.environ:
        return False
    os.environ[BLAS_THREADS_VARIABLE] = "1"
    import threadpoolctl  # loads only when the limit is applied

    threadpoolctl.ThreadpoolController().select(internal_api="openblas").limit(limits=1)
    return True
