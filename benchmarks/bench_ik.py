"""IK and kinematics timings: closed-form IK with Pinocchio polish, and the kinematic model.

    .venv/bin/python benchmarks/bench_ik.py [--poses 200] [--repeats 5] [--clock cpu]

Prints the best of `--repeats` runs, per pose or per arm configuration, in wall-clock
time, or with `--clock cpu` in this process's CPU time (steadier on a shared machine):
- `ik.solve_batch` on random reachable tool0 poses: all at once, 4 per call (what the
  pair search asks for: grasp and pre-grasp of two grasps), one per call;
- `ik.solve` (one pose, sorted, without +-2 pi copies);
- the same near the wrist singularity (wrist 2 within 1e-6 rad of straight), where the
  closed form leaves branches rough and Pinocchio's CLIK polishes them;
- the kinematic model (`robots.arm_kinematics`): chain poses of 256 configurations of
  both arms at once (the collision broad phase), one tool pose, one Jacobian.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planning import ik
from robots.arm_kinematics import ur5e_kinematics

CLOCKS = {"wall": time.perf_counter, "cpu": time.process_time}


def per_call(work: Callable[[], object], n: int, repeats: int, clock: Callable[[], float] = time.perf_counter) -> float:
    """Best time of `repeats` runs of `work` on `clock`, divided by `n`, in [us]."""
    best = np.inf
    for _ in range(repeats):
        t0 = clock()
        work()
        best = min(best, clock() - t0)
    return best / n * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--poses", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--clock", choices=sorted(CLOCKS), default="wall")
    args = parser.parse_args()
    n, r, clock = args.poses, args.repeats, CLOCKS[args.clock]
    kinematics = ur5e_kinematics()
    rng = np.random.default_rng(0)
    q = rng.uniform(-np.pi, np.pi, (n, 6))
    T = kinematics.tool_poses_batch(q)
    q_singular = q.copy()
    q_singular[:, 4] = rng.uniform(-1e-6, 1e-6, n)
    T_singular = kinematics.tool_poses_batch(q_singular)
    Q = rng.uniform(-np.pi, np.pi, (256, 2, 6))

    def timed(work: Callable[[], object], count: int) -> float:
        return per_call(work, count, r, clock)

    def by_four() -> None:
        for k in range(0, n, 4):
            ik.solve_batch(T[k : k + 4])

    rows = [
        ("solve_batch, all poses at once", timed(lambda: ik.solve_batch(T), n), "us/pose"),
        ("solve_batch, 4 poses per call (search)", timed(by_four, n), "us/pose"),
        ("solve_batch, one pose per call", timed(lambda: [ik.solve_batch(t) for t in T], n), "us/pose"),
        (
            "solve, one pose (sorted, no copies)",
            timed(lambda: [ik.solve(t, duplicates=False) for t in T], n),
            "us/pose",
        ),
        ("near-singular: solve_batch, all at once", timed(lambda: ik.solve_batch(T_singular), n), "us/pose"),
        (
            "near-singular: solve_batch, one per call",
            timed(lambda: [ik.solve_batch(t) for t in T_singular], n),
            "us/pose",
        ),
        (
            "chain poses, 256 x 2 arms batched",
            timed(lambda: kinematics.chain_poses_batch(Q), Q.size // 6),
            "us/arm",
        ),
        ("tool pose, one arm (Pinocchio)", timed(lambda: [kinematics.tool_pose(x) for x in q], n), "us"),
        ("Jacobian, one arm (Pinocchio)", timed(lambda: [kinematics.jacobian(x) for x in q], n), "us"),
    ]
    batch = ik.solve_batch(T)
    load = f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"
    print(f"== IK and kinematics ({n} random poses; {load}; best of {r}, {args.clock} clock)")
    for name, value, unit in rows:
        print(f"{name:42s} {value:8.1f} {unit}")
    print(
        f"valid branches {batch.valid.sum(1).mean():.2f}/8 per pose, max FK error {batch.error[batch.valid].max():.1e}"
    )


if __name__ == "__main__":
    main()
