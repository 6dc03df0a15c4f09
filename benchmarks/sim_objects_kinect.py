"""Prints build time, size and mass per object family, and the simulated Kinect's render time.

Usage: PYTHONPATH=. .venv/bin/python benchmarks/sim_objects_kinect.py [--seeds N] [--renders N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from robots.cell_config import load_cell_config
from sim_cell.kinect import render_object_views
from sim_cell.objects import FAMILIES, make_object
from sim_cell.placement import random_table_pose


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--renders", type=int, default=5)
    args = parser.parse_args()
    print(f"{'family':14s} {'build [s]':>9s} {'size [m]':>13s} {'mass [kg]':>13s} {'faces':>6s}")
    for family in FAMILIES:
        times, sizes, masses, faces = [], [], [], []
        for seed in range(args.seeds):
            t0 = time.perf_counter()
            obj = make_object(family, seed)
            times.append(time.perf_counter() - t0)
            sizes.append(obj.size)
            masses.append(obj.mass)
            faces.append(len(obj.mesh.faces))
        print(
            f"{family:14s} {np.mean(times):9.3f} {min(sizes):6.2f}-{max(sizes):<6.2f} "
            f"{min(masses):6.2f}-{max(masses):<6.2f} {int(np.mean(faces)):6d}"
        )
    config = load_cell_config()
    obj = make_object("chair", 0)
    rng = np.random.default_rng(0)
    T = random_table_pose(obj, rng, config)
    for noise in (False, True):
        render_object_views(obj, T, config, rng, noise=noise)  # warm-up
        t0 = time.perf_counter()
        for _ in range(args.renders):
            render_object_views(obj, T, config, rng, noise=noise)
        elapsed = (time.perf_counter() - t0) / args.renders
        print(f"render_object_views (2 x 640x576, noise={noise}): {elapsed:.3f} s")


if __name__ == "__main__":
    main()
