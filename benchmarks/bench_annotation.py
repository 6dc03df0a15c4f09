"""Annotation speed: seconds per object, and the Bimanual Pair Matcher's time for 512 grasps.

Run:  .venv/bin/python benchmarks/bench_annotation.py [--objects 6] [--threads 1]

Prints, per procedural object: sampling 512 antipodal grasps, scoring every admissible
pair (DA2 metrics + collision), the whole annotation (what `cell dataset` spends per
object besides rendering and writing), and the full per-object generation including the
two simulated Kinect views and the HDF5 file. Then the matcher's `match()` on 512 grasps
(contacts by ray casting, gripper-object collision, all pairs), split into its stages.
Goal (issue 3): annotation < 10 s per object on one core; DA2 needed ~18 thread-minutes.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=6)
    parser.add_argument("--threads", type=int, default=1, help="BLAS / torch / Open3D threads (1 = one core)")
    parser.add_argument("--repeats", type=int, default=3, help="matcher timing repeats (best is printed)")
    args = parser.parse_args()
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = str(args.threads)
    # Imported after the thread variables are set: BLAS and OpenMP read them when they load.
    import numpy as np
    import torch

    torch.set_num_threads(args.threads)

    from grasping.grasp_set import GraspSet
    from grasping.gripper_collision import ObjectCollisionModel, grippers_collide
    from grasping.pair_matcher import BimanualPairMatcher, find_contacts
    from grasping.quality import bimanual_quality
    from grasping.sampler import sample_antipodal
    from sim_cell.dataset_generation import GenerationConfig, annotate_object, generate_object
    from sim_cell.objects import FAMILIES, make_object

    config = GenerationConfig()
    print(
        f"annotation, one process, {args.threads} thread(s); {config.n_grasps} grasps, {config.n_pairs} pairs per object"
    )
    print("(wall-clock seconds; on a shared machine the cpu column is the process's own CPU time)")
    print(
        f"{'object':<22}{'faces':>7}{'grasps':>8}{'pairs':>9}{'sample s':>10}{'score s':>9}{'annotate s':>12}{'cpu s':>7}{'full s':>8}"
    )
    annotate_times, annotate_cpu, full_times = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.objects):
            obj = make_object(FAMILIES[k % len(FAMILIES)], 1000 + k)
            rng = np.random.default_rng(k)
            T = np.eye(4)
            t0 = time.perf_counter()
            model = ObjectCollisionModel(obj.mesh)
            found = sample_antipodal(model, config.n_grasps, rng)
            t1 = time.perf_counter()
            scores = BimanualPairMatcher(model, obj.com, check_object_collision=False).score_pairs(found.grasps)
            t2, c2 = time.perf_counter(), time.process_time()
            annotate_object(obj.mesh, obj.com, T, np.random.default_rng(k), config)
            t3, c3 = time.perf_counter(), time.process_time()
            annotate_cpu.append(c3 - c2)
            result = generate_object(k, 0, Path(tmp), None, config)
            annotate_times.append(t3 - t2)
            full_times.append(result.seconds)
            print(
                f"{obj.name:<22}{len(obj.mesh.faces):>7}{len(found):>8}{len(scores.i):>9}"
                f"{t1 - t0:>10.2f}{t2 - t1:>9.2f}{t3 - t2:>12.2f}{c3 - c2:>7.2f}{result.seconds:>8.2f}"
            )
    print(
        f"mean annotation {np.mean(annotate_times):.2f} s/object wall ({np.mean(annotate_cpu):.2f} s cpu), "
        f"full generation {np.mean(full_times):.2f} s/object wall"
    )

    print("\nBimanual Pair Matcher, K = 512 grasps (best of repeats)")
    obj = make_object("chair", 1)
    found = sample_antipodal(obj.mesh, 512, np.random.default_rng(0))
    grasps: GraspSet = found.grasps
    matcher = BimanualPairMatcher(obj.mesh, obj.com)
    stages: dict[str, list[float]] = {}

    def timed(name: str, fn):
        start, cpu = time.perf_counter(), time.process_time()
        out = fn()
        stages.setdefault(name, []).append((time.perf_counter() - start, time.process_time() - cpu))
        return out

    for _ in range(args.repeats):
        contacts = timed("contacts (ray casting)", lambda: find_contacts(matcher.model, grasps))
        timed("gripper-object (FCL)", lambda: matcher.model.gripper_collides(grasps.poses, grasps.widths))
        result = timed("match() total", lambda: matcher.match(grasps))
        ii, jj = np.triu_indices(len(grasps), 1)
        timed(
            f"gripper-gripper SAT, all {len(ii)} pairs",
            lambda: grippers_collide(grasps.poses[ii], grasps.widths[ii], grasps.poses[jj], grasps.widths[jj]),
        )
        pts = np.concatenate([contacts.points[ii], contacts.points[jj]], 1)
        nrm = np.concatenate([contacts.normals[ii], contacts.normals[jj]], 1)
        timed(
            f"DA2 quality, all {len(ii)} pairs",
            lambda: bimanual_quality(pts, nrm, obj.com, torque_scale=matcher.torque_scale),
        )
    print(f"  {'stage':<40}{'wall ms':>9}{'cpu ms':>9}")
    for name, values in stages.items():
        wall, cpu = min(values)
        print(f"  {name:<40}{1000 * wall:>9.1f}{1000 * cpu:>9.1f}")
    print(f"  anchors with a partner: {result.valid.sum()} / {len(grasps)}")


if __name__ == "__main__":
    main()
