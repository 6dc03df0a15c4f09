"""Write the user-like mesh set (`sim_cell.objects.user_meshes`) into a folder, and say what each is.

    PYTHONPATH=. .venv/bin/python benchmarks/make_user_meshes.py --out DIR [--no-broken] [--import]

With --import, every file is then imported as `cell eval --objects DIR` would (largest
extent 0.8 m) and the repairs done, or the reason a file is skipped, are printed.
"""

from __future__ import annotations

import argparse
import time

from sim_cell.objects import load_mesh_folder
from sim_cell.objects.user_meshes import USER_MESHES, write_user_meshes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, metavar="DIR")
    parser.add_argument("--no-broken", action="store_true", help="leave out the deliberately broken files")
    parser.add_argument("--import", dest="check", action="store_true", help="import every file and print its repairs")
    args = parser.parse_args()

    paths = write_user_meshes(args.out, broken=not args.no_broken)
    for entry in USER_MESHES:
        print(f"{entry.name}.{entry.fmt:4s} [{entry.unit:4s}] {entry.what}")
    print(f"{len(paths)} files in {args.out}")
    if args.check:
        t0 = time.perf_counter()
        objects, skipped = load_mesh_folder(args.out, 0.8)
        print(f"imported {len(objects)} of {len(objects) + len(skipped)} in {time.perf_counter() - t0:.1f} s")
        for obj in objects:
            kinds = [part.kind for part in obj.parts]
            parts = ", ".join(f"{kinds.count(k)} {k}" for k in sorted(set(kinds)))
            print(f"  {obj.name:28s} {obj.mass:4.2f} kg, parts: {parts}; {'; '.join(obj.repairs) or 'a clean solid'}")
        for s in skipped:
            print(f"  skipped {s.path.name}: {s.reason}")


if __name__ == "__main__":
    main()
