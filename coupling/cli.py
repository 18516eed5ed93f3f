"""``vansdem``: the command line.

    vansdem run SCENE.toml [-o OUTPUT_DIR]
    vansdem mesh dfg-2d [--level N] [--order 1|2] -o FILE.msh

Bad input exits with code 2 and one line naming the key, the value and what is allowed.
"""

from __future__ import annotations

import argparse
import sys


def _run(args) -> int:
    from fem_fluid import FluidError
    from fem_fluid import _dolfinx as dx
    from meshes.load import MeshError

    from .run import run_scene
    from .scene import SceneError, load_scene

    comm = dx.MPI.COMM_WORLD
    try:
        sc = load_scene(args.scene)
        summary = run_scene(sc, output_dir=args.output, comm=comm)
    except (SceneError, MeshError) as e:
        if comm.rank == 0:
            print(f"vansdem: scene error: {e}", file=sys.stderr)
        return 2
    except FluidError as e:
        if comm.rank == 0:
            print(f"vansdem: fluid solver error: {e}", file=sys.stderr)
        return 3
    if comm.rank == 0:
        keys = [k for k in ("cD", "cL", "dp", "cD_max", "cL_max", "St") if summary.get(k) is not None]
        print("[vansdem] results: " + ", ".join(f"{k} = {summary[k]:.6g}" for k in keys))
        print(f"[vansdem] wall time {summary['wall_total_s']:.1f} s; written to "
              f"{summary['fields']}, {summary['history']} and summary.json beside them")
    return 0


def _mesh(args) -> int:
    from fem_fluid import _dolfinx as dx
    from meshes import benchmarks
    from meshes.load import MeshError

    comm = dx.MPI.COMM_WORLD
    if args.generator not in benchmarks.GENERATORS:
        print(f"vansdem: mesh generator {args.generator!r}: one of "
              f"{sorted(benchmarks.GENERATORS)}", file=sys.stderr)
        return 2
    try:
        tm = benchmarks.GENERATORS[args.generator](comm, level=args.level, order=args.order,
                                                   write=args.output)
    except MeshError as e:
        print(f"vansdem: mesh error: {e}", file=sys.stderr)
        return 2
    if comm.rank == 0:
        print(f"[vansdem] {args.generator} level {args.level}: {tm.num_cells()} cells -> {args.output}")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="vansdem", description="CFD-DEM with a stabilised VANS solver")
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run a scene file")
    r.add_argument("scene")
    r.add_argument("-o", "--output", default=None, help="output directory (default results/NAME)")
    r.set_defaults(fn=_run)
    m = sub.add_parser("mesh", help="generate a mesh and write it as .msh")
    m.add_argument("generator")
    m.add_argument("--level", type=int, default=0)
    m.add_argument("--order", type=int, default=1)
    m.add_argument("-o", "--output", required=True)
    m.set_defaults(fn=_mesh)
    args = ap.parse_args(argv)
    return args.fn(args)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
