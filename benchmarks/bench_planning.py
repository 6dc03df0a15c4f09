"""Planning benchmarks: IK, coordinated Cartesian segments, OMPL planners, and seeded scenes.

    .venv/bin/python benchmarks/bench_planning.py                 # everything, 50 scenes
    .venv/bin/python benchmarks/bench_planning.py --only scenes --scenes 20
    .venv/bin/python benchmarks/bench_planning.py --only ik cartesian planners

Sections:
- ik: closed-form (8 branches + Pinocchio polish) against Pinocchio's damped-least-squares
  CLIK from many random seeds, on random reachable tool0 poses: time per pose, how many
  distinct solutions each finds, how often it finds the one the pose came from.
- cartesian: the analytic per-knot solver against mink (both arms at once, daqp) on a
  0.15 m coordinated lift: time, tracking error, drift of the TCPs' relative pose.
- planners: RRTConnect vs RRT vs BKPIECE1 on a 6-D transit around a wall.
- filter: the vectorised deployability filter (`planning.deployability`) on 512 random
  pairs around the box scene and its 2048-point cloud: per-grasp and per-pair times.
- scenes: objects of every family (`sim_cell.objects.make_object`) at random table poses
  (`sim_cell.placement.random_table_pose`), ranked pairs from `grasping.load_model()`
  when its checkpoint exists, else H3's antipodal sampler + analytic DA2 pairing. For each
  scene: whether the search finds a feasible pair, against an exhaustive search (all IK
  branches, 3 s OMPL budget); time to the first feasible pair and to the full plan; the
  rejections counted by code (and stage), as the planner types them.

Timings are wall-clock on this (shared) machine; the load average is printed with them.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import trimesh
from scipy.spatial.transform import Rotation
from tqdm import tqdm

import grasping
import robots
from grasping.baselines import analytic_pairs
from grasping.candidates import GraspCandidates
from grasping.sampler import sample_antipodal
from planning import (
    NoFeasiblePairError,
    PlannerOptions,
    ik,
    plan_pick_lift,
)
from planning.cartesian import AnalyticCartesianSolver, MinkCartesianSolver, grasp_poses, line_targets
from planning.deployability import deployable_pairs, grasp_checks
from planning.example_scenes import BOX_CENTER, BOX_HALF, box_cloud, left_at, side_pair, wall_world
from planning.motion_planner import JointSpacePlanner, MotionPlanningError
from planning.rejection import PlanStage, Rejection, RejectionCode, count_by_code
from planning.search import PickLiftSearch
from robots import robotiq_2f140 as gripper
from robots.arm_kinematics import ur5e_kinematics
from sim_cell.objects import FAMILIES, make_object
from sim_cell.placement import random_table_pose

OPEN = np.full(2, gripper.MAX_OPENING)  # both grippers open [m]


def _load() -> str:
    return f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores"


# -- IK ------------------------------------------------------------------------------------
def bench_ik(n_poses: int = 100, n_seeds: int = 20) -> None:
    kinematics = ur5e_kinematics()
    rng = np.random.default_rng(0)
    q_true = rng.uniform(-np.pi, np.pi, (n_poses, 6))
    T_base = kinematics.tool_poses_batch(q_true)

    t0 = time.perf_counter()
    batch = ik.solve_batch(T_base)
    t_batch = (time.perf_counter() - t0) / n_poses
    t0 = time.perf_counter()
    n_cf, hit_cf = [], 0
    for k in range(n_poses):
        sols = ik.solve(T_base[k], q_ref=q_true[k], duplicates=False)
        n_cf.append(len(sols))
        hit_cf += np.abs(ik._wrap(sols[0] - q_true[k])).max() < 1e-6
    t_cf = (time.perf_counter() - t0) / n_poses
    err_cf = batch.error[batch.valid].max()

    t0 = time.perf_counter()
    n_pin, hit_pin, found_any = [], 0, 0
    for k in range(n_poses):
        sols = []
        for _ in range(n_seeds):
            result = kinematics.clik(
                T_base[k], rng.uniform(-np.pi, np.pi, 6), iterations=100, tolerance=1e-9, damping=1e-3
            )
            if result.error >= 1e-9:
                continue
            q = ik._wrap(result.q)
            if all(np.abs(ik._wrap(q - s)).max() > 1e-4 for s in sols):
                sols.append(q)
        n_pin.append(len(sols))
        found_any += bool(sols)
        hit_pin += any(np.abs(ik._wrap(s - q_true[k])).max() < 1e-6 for s in sols)
    t_pin = (time.perf_counter() - t0) / n_poses
    print(f"\n== IK ({n_poses} random reachable poses; {_load()})")
    print(
        f"closed form, batched        {t_batch * 1e6:8.0f} us/pose  branches {batch.valid.sum(1).mean():.2f}/8  max FK error {err_cf:.1e}"
    )
    print(
        f"closed form, one pose       {t_cf * 1e6:8.0f} us/pose  solutions {np.mean(n_cf):.2f}  original found {hit_cf}/{n_poses}"
    )
    print(
        f"Pinocchio CLIK, {n_seeds} seeds    {t_pin * 1e6:8.0f} us/pose  solutions {np.mean(n_pin):.2f}  original found {hit_pin}/{n_poses}  any found {found_any}/{n_poses}"
    )


# -- Cartesian -------------------------------------------------------------------------------
def box_scene():
    return box_cloud(BOX_CENTER, BOX_HALF, 3000, np.random.default_rng(0)), side_pair()


def bench_cartesian(repeats: int = 5) -> None:
    cell = robots.load_cell()
    q0 = np.concatenate([cell.config.arm("left").home, cell.config.arm("right").home])
    points, pair = box_scene()
    search = PickLiftSearch(cell, points)
    candidates = GraspCandidates.from_pairs([pair])
    candidate = next(c for c in search.screen(candidates, 0, search.deployability(candidates), q0)
                     if not isinstance(c, Rejection))  # fmt: skip
    Tb = search.T_world_base
    q_grasp = candidate.approach[-1]
    up = np.array([0.0, 0.0, 0.15])
    targets = line_targets(grasp_poses(Tb, q_grasp), np.stack([up, up]), 0.005)
    print(f"\n== Coordinated lift, 0.15 m in {len(targets)} knots ({_load()})")
    for name, solver in (
        ("analytic (closed form)", AnalyticCartesianSolver(Tb)),
        ("mink + daqp", MinkCartesianSolver(cell.mjcf())),
    ):
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            path = solver.solve(targets, q_grasp)
            times.append(time.perf_counter() - t0)
        T = np.stack([grasp_poses(Tb, q) for q in path.q])
        pos_err = np.linalg.norm(T[:, :, :3, 3] - targets[:, :, :3, 3], axis=-1).max()
        rel = np.linalg.inv(T[:, 0]) @ T[:, 1]
        rel0 = np.linalg.inv(targets[0, 0]) @ targets[0, 1]
        rel_err = np.linalg.norm(rel[:, :3, 3] - rel0[:3, 3], axis=-1).max()
        print(
            f"{name:24s} {np.median(times) * 1000:7.1f} ms  max TCP error {pos_err:.1e} m  relative-pose drift {rel_err:.1e} m"
        )


# -- planners --------------------------------------------------------------------------------
def bench_planners(seeds: int = 5) -> None:
    cell = robots.load_cell()
    q0 = np.concatenate([cell.config.arm("left").home, cell.config.arm("right").home])
    a = left_at(cell, q0, [0.0, 0.40, 0.30])
    b = left_at(cell, q0, [0.0, -0.05, 0.30])
    world = wall_world(cell, a, b, half_size=0.1)
    print(f"\n== OMPL, 6-D transit around a wall, {seeds} seeds ({_load()})")
    for name in ("RRTConnect", "RRT", "BKPIECE1"):
        planner = JointSpacePlanner(world, name)
        times, lengths, ok = [], [], 0
        for seed in range(seeds):
            t0 = time.perf_counter()
            try:
                path = planner.plan(a, b, OPEN, arms="left", time_limit=5.0, seed=seed)
            except MotionPlanningError:
                times.append(time.perf_counter() - t0)
                continue
            times.append(time.perf_counter() - t0)
            ok += 1
            lengths.append(np.linalg.norm(np.diff(path.waypoints, axis=0), axis=1).sum())
        print(
            f"{name:11s} solved {ok}/{seeds}  median {np.median(times):6.2f} s  "
            f"path {np.median(lengths) if lengths else float('nan'):5.2f} rad"
        )


# -- deployability filter -------------------------------------------------------------------
def bench_filter(n_pairs: int = 512, repeats: int = 5) -> None:
    cell = robots.load_cell()
    rng = np.random.default_rng(0)
    points = box_cloud(BOX_CENTER, BOX_HALF, 2600, rng)[:2048]
    poses = np.tile(np.eye(4), (n_pairs, 2, 1, 1))
    poses[..., :3, :3] = Rotation.random(2 * n_pairs, random_state=0).as_matrix().reshape(n_pairs, 2, 3, 3)
    poses[..., :3, 3] = BOX_CENTER + rng.uniform(-0.3, 0.3, (n_pairs, 2, 3))
    candidates = GraspCandidates(poses, rng.uniform(0.02, 0.14, (n_pairs, 2)), rng.uniform(0, 1, n_pairs))
    flat_p, flat_w = candidates.poses.reshape(-1, 4, 4), candidates.widths.reshape(-1)
    times = {"grasp_checks": [], "deployable_pairs": []}
    for _ in range(repeats):
        t0 = time.perf_counter()
        grasp_checks(flat_p, flat_w, cell, points)
        times["grasp_checks"].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        checks = deployable_pairs(candidates, cell, points)
        times["deployable_pairs"].append(time.perf_counter() - t0)
    print(f"\n== Deployability filter, {n_pairs} pairs, {len(points)} cloud points ({_load()})")
    print(
        f"grasp_checks     ({2 * n_pairs} grasps, both arms)  median {np.median(times['grasp_checks']) * 1000:6.1f} ms"
    )
    print(
        f"deployable_pairs ({n_pairs} pairs, both assignments) median {np.median(times['deployable_pairs']) * 1000:6.1f} ms"
        f"  ({int(checks.ok.sum())} pass: {count_by_code(_rejections_of(checks))})"
    )


def _rejections_of(checks):
    return [Rejection(m, int(checks.assignment[m]), PlanStage.DEPLOYABILITY, RejectionCode(int(c)))
            for m, c in enumerate(checks.codes) if c != RejectionCode.OK]  # fmt: skip


# -- scenes ----------------------------------------------------------------------------------
def scene(index: int, cell, n_pairs: int = 50, pairs_from: str = "auto"):
    """(name, world cloud (N, 3), ranked `GraspCandidates` in the world frame, source of the pairs).

    pairs_from: "network" (`grasping.load_model()`), "analytic" (antipodal sampler + DA2
    pairing on the mesh) or "auto" (the network when its checkpoint loads).
    """

    rng = np.random.default_rng(1000 + index)
    family = FAMILIES[index % len(FAMILIES)]
    obj = make_object(family, index)
    T_world_object = random_table_pose(obj, rng, cell.config)
    mesh = obj.mesh.copy()
    mesh.apply_transform(T_world_object)
    points, _ = trimesh.sample.sample_surface(mesh, 2048, seed=index)
    points = points[points[:, 2] > 0.005]  # the face on the table is not seen
    if pairs_from in ("auto", "network"):
        try:
            return obj.name, points, _predictor().predict_candidates(points, n_pairs), "network"
        except Exception:  # no checkpoint yet: the analytic pairs stand in
            if pairs_from == "network":
                raise
    sampled = sample_antipodal(obj.mesh, 64, rng)
    pairs = analytic_pairs(sampled.grasps, obj.com, sampled.contacts, sampled.normals, n_pairs=n_pairs)
    return obj.name, points, GraspCandidates.from_pairs(pairs, "analytic").transformed(T_world_object), "analytic"


_PREDICTOR = []


def _predictor():
    if not _PREDICTOR:
        _PREDICTOR.append(grasping.load_model())
    return _PREDICTOR[0]


def bench_scenes(
    n_scenes: int = 50, exhaustive: bool = True, planner: str = "RRTConnect", pairs_from: str = "auto"
) -> None:
    cell = robots.load_cell()
    q0 = np.concatenate([cell.config.arm("left").home, cell.config.arm("right").home])
    fast = PlannerOptions(planner=planner)
    full = PlannerOptions(planner=planner, ik_branches_per_arm=16, planning_time=3.0, time_budget=60.0)
    rows, rejections = [], []
    sources = Counter()
    for index in tqdm(range(n_scenes), desc="scenes", file=sys.stderr):
        name, points, pairs, source = scene(index, cell, pairs_from=pairs_from)
        sources[source] += 1
        row = {"name": name, "pairs": len(pairs)}
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            plan = plan_pick_lift(cell, pairs, points, q0, fast)
            row.update(
                found=True,
                rank=plan.pair_index,
                first=plan.timings["first_feasible_pair"],
                cpu=time.process_time() - c0,
                total=plan.timings["total"],
                screen=plan.timings.get("screen", 0.0),
                motion=plan.timings.get("motion", 0.0),
                validation=plan.timings.get("validation", 0.0),
            )
            rejections += plan.rejected
        except NoFeasiblePairError as error:
            row.update(found=False, total=time.perf_counter() - t0)
            rejections += error.rejections
        if exhaustive:
            try:
                best = plan_pick_lift(cell, pairs, points, q0, full)
                row.update(exists=True, exhaustive_rank=best.pair_index)
            except NoFeasiblePairError:
                row.update(exists=False)
        rows.append(row)

    found = [r for r in rows if r["found"]]
    print(f"\n== Scenes: {n_scenes} ({dict(sources)} pairs, up to 50 each; transits by {planner}; {_load()})")
    if exhaustive:
        exists = [r for r in rows if r.get("exists")]
        both = [r for r in exists if r["found"]]
        print(
            f"feasible pair exists (exhaustive): {len(exists)}/{n_scenes};  found by the search: {len(both)}/{len(exists)}"
            f"  (search found {len(found)} in all)"
        )
        same = sum(r["rank"] == r["exhaustive_rank"] for r in both)
        print(f"same pair as the exhaustive search: {same}/{len(both)}")
    if found:
        first = np.array([r["first"] for r in found])
        total = np.array([r["total"] for r in found])
        print(
            f"time to first feasible pair: median {np.median(first) * 1000:.0f} ms  (p90 {np.percentile(first, 90) * 1000:.0f} ms)"
        )
        print(
            f"time to full validated plan: median {np.median(total) * 1000:.0f} ms  (p90 {np.percentile(total, 90) * 1000:.0f} ms)"
            f"  CPU time median {np.median([r['cpu'] for r in found]) * 1000:.0f} ms"
        )
        for key in ("screen", "motion", "validation"):
            print(f"  {key:10s} median {np.median([r[key] for r in found]) * 1000:.0f} ms")
        print(f"rank of the chosen pair: median {np.median([r['rank'] for r in found]):.0f}")
    print("rejections by code (first failing test), and by stage within each code:")
    by_stage = Counter((r.code.label, str(r.stage)) for r in rejections)
    for code, count in count_by_code(rejections).items():
        stages = ", ".join(f"{stage} {n}" for (c, stage), n in by_stage.most_common() if c == code)
        print(f"  {count:5d}  {code:20s} ({stages})")
    for r in rows:
        print(
            f"  {r['name']:18s} found={r['found']!s:5s} rank={r.get('rank', '-')!s:3s} exists={r.get('exists', '?')!s:5s} "
            f"total={r['total'] * 1000:.0f} ms"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="+", choices=["ik", "cartesian", "planners", "filter", "scenes"], default=None)
    parser.add_argument("--scenes", type=int, default=50)
    parser.add_argument("--no-exhaustive", action="store_true")
    parser.add_argument("--planner", default="RRTConnect", help="OMPL planner of the scenes' transits")
    parser.add_argument(
        "--pairs",
        choices=["auto", "network", "analytic"],
        default="auto",
        help="where the scenes' ranked pairs come from (auto: the network if its checkpoint loads)",
    )
    args = parser.parse_args()
    sections = args.only or ["ik", "cartesian", "planners", "filter", "scenes"]
    if "ik" in sections:
        bench_ik()
    if "cartesian" in sections:
        bench_cartesian()
    if "planners" in sections:
        bench_planners()
    if "filter" in sections:
        bench_filter()
    if "scenes" in sections:
        bench_scenes(args.scenes, exhaustive=not args.no_exhaustive, planner=args.planner, pairs_from=args.pairs)
    sys.stdout.flush()
    os._exit(0)  # skip OMPL's nanobind leak report at teardown


if __name__ == "__main__":
    main()
