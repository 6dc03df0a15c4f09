"""Physics that matches the geometry: the mesh-sampled oracle on imported vs procedural objects.

For every object: antipodal grasps sampled on the true mesh (`grasping.sampler.sample_antipodal`,
256), paired by the analytic DA2 quality on the mesh with the true centre of mass
(`grasping.baselines.analytic_pairs`, 512 ranked pairs); `--trials` ranks drawn from the
top 30% run in `sim_cell.grasp_trial` with `cell eval`'s parameters (no table). Printed per
collision model of the imported meshes (`load_mesh_object(collision=...)`):

- import [s]: repair + physics parts (CoACD for "convex"); compile [s]: the trial model;
- s/trial: wall time per trial (one process); in_object: share of `gripper_in_object`;
- top30: success [%] of the drawn top-30% ranks.

Models: "cut" (default: convex pieces as hulls, the rest cut on an adaptive grid),
"sdf" (the rest as MuJoCo mesh SDFs), "sdf@10" (the same with `<option sdf_initpoints="10">`,
40 by default), "coacd" (CoACD, threshold 0.08, 16 pieces: the import before),
"coacd-fine" (CoACD 0.03, 64 pieces).

    PYTHONPATH=. .venv/bin/python benchmarks/bench_mesh_physics.py --meshes DIR [--trials 24] \
        [--models cut,sdf,sdf@10,coacd,coacd-fine] [--procedural 8] [--size 0.7]

DIR: e.g. the user-like set of `benchmarks/make_user_meshes.py`.
"""

from __future__ import annotations

import argparse
import time
from collections import Counter

import numpy as np

from cell.evaluation import EVAL_PARAMS, resolve_objects
from grasping.baselines import analytic_pairs
from grasping.candidates import GraspCandidates
from grasping.sampler import sample_antipodal
from sim_cell.grasp_trial import TrialSimulator, trial_model_xml
from sim_cell.objects import load_mesh_object, readable_mesh_files

MODELS = {
    "cut": dict(collision="cut"),
    "sdf": dict(collision="sdf"),
    "sdf@10": dict(collision="sdf"),
    "coacd": dict(collision="coacd", threshold=0.08, max_pieces=16),
    "coacd-fine": dict(collision="coacd", threshold=0.03, max_pieces=64),
}


def top_pairs(obj: object, n_trials: int, seed: int) -> list:
    """`n_trials` pairs drawn (seeded) from the top 30% of the mesh oracle's 512 ranked pairs."""
    found = sample_antipodal(obj.mesh, 256, np.random.default_rng(seed))
    pairs = analytic_pairs(found.grasps, obj.com, found.contacts, found.normals, 512)
    top = pairs[: max(1, round(0.3 * len(pairs)))]
    pick = np.random.default_rng(seed + 1).choice(len(top), size=min(n_trials, len(top)), replace=False)
    return [top[i] for i in np.sort(pick)]


def trial(obj: object, pairs: list, initpoints: int | None) -> dict:
    T_world_object = np.eye(4)
    T_world_object[2, 3] = -obj.mesh.bounds[0, 2]  # its lowest point on the table top
    xml = trial_model_xml(obj, T_world_object, "normal", EVAL_PARAMS)
    if initpoints is not None:
        xml = xml.replace("<option ", f'<option sdf_initpoints="{initpoints}" ', 1)
    t0 = time.perf_counter()
    simulator = TrialSimulator(xml, EVAL_PARAMS)
    compile_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    candidates = GraspCandidates.from_pairs(pairs).transformed(T_world_object)
    results = [simulator.run(poses, widths) for poses, widths in zip(candidates.poses, candidates.widths)]
    per_trial = (time.perf_counter() - t0) / max(1, len(results))
    reasons = Counter(r.reason for r in results)
    n = max(1, len(results))
    return dict(compile=compile_s, per_trial=per_trial, in_object=100 * reasons["gripper_in_object"] / n,
                top30=100 * reasons["success"] / n, reasons=dict(reasons), n=len(results))  # fmt: skip


def row(label: str, model: str, import_s: float, parts: int, r: dict) -> dict:
    print(
        f"{label:30s} {model:12s} import {import_s:6.1f}s parts {parts:3d} compile {r['compile']:5.2f}s "
        f"{r['per_trial']:6.3f} s/trial  in_object {r['in_object']:5.1f}%  top30 {r['top30']:5.1f}%  {r['reasons']}",
        flush=True,
    )
    return r


def summary(name: str, rows: list[dict]) -> None:
    """Means over the objects that had pairs to try (an object too big for the gripper has none)."""
    rows = [r for r in rows if r["n"] > 0]
    if rows:
        print(
            f"== {name:28s} objects {len(rows):2d}  top30 {np.mean([r['top30'] for r in rows]):5.1f}%  "
            f"in_object {np.mean([r['in_object'] for r in rows]):5.1f}%  {np.mean([r['per_trial'] for r in rows]):.3f} s/trial"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--meshes", required=True, metavar="DIR")
    parser.add_argument("--trials", type=int, default=24, help="top-30%% ranks tried per object")
    parser.add_argument("--models", default="cut,sdf,sdf@10,coacd,coacd-fine")
    parser.add_argument("--procedural", type=int, default=8, help="seeded procedural test objects")
    parser.add_argument("--size", type=float, default=0.7, help="imported meshes' largest extent [m]")
    args = parser.parse_args()

    files, skipped = readable_mesh_files(args.meshes)
    for s in skipped:
        print(f"skipped {s.path.name}: {s.reason}")
    procedural = []
    for k, factory in enumerate(resolve_objects(str(args.procedural)) if args.procedural > 0 else []):
        obj = factory()
        procedural.append(
            row(obj.name, "procedural", 0.0, len(obj.parts), trial(obj, top_pairs(obj, args.trials, k), None))
        )
    summary("procedural", procedural)
    for model in args.models.split(","):
        rows = []
        for k, path in enumerate(files):
            t0 = time.perf_counter()
            obj = load_mesh_object(path, args.size, **MODELS[model])
            import_s = time.perf_counter() - t0
            pairs = top_pairs(obj, args.trials, 100 + k)
            rows.append(
                row(path.name, model, import_s, len(obj.parts), trial(obj, pairs, 10 if model == "sdf@10" else None))
            )
        summary(f"imported, {model}", rows)


if __name__ == "__main__":
    main()
