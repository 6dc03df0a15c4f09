"""Dry-run success over seeded objects across the families: prints each run and the rate.

    .venv/bin/python benchmarks/dry_run_success.py [--n 20] [--grasp-source auto|model|analytic|oracle] [--json OUT]

`--start K --n M` runs objects K .. K+M-1 only, so that two processes can share the set.

Object k is family FAMILIES[k % F] with seed k // F (F = number of families), so 20
objects cover every family once and the first two twice. Each runs the full routine in the simulated cell (noisy cameras,
registration, grasp source, planner, MuJoCo); success means the object rose with both
grippers holding it.
"""

from __future__ import annotations

import argparse
import collections
import json
import sys
import time

from cell.blas_threads import hold_blas_to_one_thread
from cell.dry_run import DryRunSetup, dry_run, resolved_source_name
from cell.pick_lift import PickLiftOptions
from sim_cell.objects import FAMILIES


def main() -> int:
    hold_blas_to_one_thread()  # as `cell dry-run` does
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=20)
    parser.add_argument("--start", type=int, default=0, help="index of the first object")
    parser.add_argument("--grasp-source", default="auto", choices=("auto", "model", "analytic", "oracle"))
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--families", default=None, help="comma-separated subset of families")
    parser.add_argument(
        "--attempts", type=int, default=2, help="grasps tried when one closes on nothing (as cell dry-run)"
    )
    parser.add_argument("--json", default=None, metavar="OUT", help="write the per-object results here")
    args = parser.parse_args()

    families = args.families.split(",") if args.families else list(FAMILIES)
    rows = []
    for k in range(args.start, args.start + args.n):
        family, seed = families[k % len(families)], k // len(families)
        setup = DryRunSetup(
            object=family,
            seed=seed,
            grasp_source=args.grasp_source,
            checkpoint=args.checkpoint,
            options=PickLiftOptions(attempts=args.attempts, seed=seed),
        )
        t0 = time.perf_counter()
        try:
            report, scene = dry_run(setup)
            row = {
                "object": scene.obj.name,
                "success": report.success,
                "stage": report.failure_stage,
                "fault": report.fault,
                "reason": report.failure_reason,
                "lift_m": report.object_lift,
                "pair_index": report.pair_index,
                "attempts": report.attempts,
                "events": list(report.events),
            }
        except Exception as error:  # a crash is a failure of the run, reported as such
            row = {
                "object": f"{family}_{seed:04d}",
                "success": False,
                "stage": "crash",
                "fault": type(error).__name__,
                "reason": str(error),
                "lift_m": None,
                "pair_index": None,
            }
        row["seconds"] = round(time.perf_counter() - t0, 1)
        rows.append(row)
        status = "OK  " if row["success"] else "FAIL"
        detail = (
            f"lift {100 * row['lift_m']:.1f} cm"
            if row["success"]
            else f"{row['stage']}/{row['fault']}: {str(row['reason'])[:160]}"
        )
        print(f"{status} {row['object']:<20} {row['seconds']:6.1f} s  {detail}", flush=True)
    n_ok = sum(r["success"] for r in rows)
    print(
        f"\ngrasp source: {resolved_source_name(DryRunSetup(grasp_source=args.grasp_source, checkpoint=args.checkpoint))}"
    )
    print(f"dry-run success: {n_ok}/{len(rows)} = {100 * n_ok / max(len(rows), 1):.0f}%")
    for (stage, fault), count in collections.Counter(
        (r["stage"], r["fault"]) for r in rows if not r["success"]
    ).most_common():
        print(f"  {count} x {stage} / {fault}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(rows, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
