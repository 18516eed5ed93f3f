"""Cost growth of the fluid solver's presets in 3D: DFG 3D-1Z (Schäfer & Turek 1996: channel of
square section, cylinder through its height, steady, Re 20, parabolic inflow of peak 0.45).

For stabilised P1-P1 and Taylor-Hood P2-P1 (curved cells) over the mesh levels, with the
``direct`` preset (MUMPS) as far as it fits in memory and the ``iterative`` one (field-split
Schur complement: selfp + AMG for P1-P1, PCD + smoothed aggregation for P2-P1; for P1-P1 also
``iterative:pcd+selfp``, the sum of PCD's and selfp's inverses): dofs, ranks,
Newton and Krylov iterations, wall time, peak memory per rank and the errors of cD and cL
against the FeatFlow reference.  Each case runs in its own MPI job (its peak memory is its own,
and a factorisation that does not fit ends only that case).  Then the iterative P2-P1 level 0 on
1, 2, 4 and 8 ranks (4 and 8 oversubscribed on a 2-core machine: a check of the solution and the
iteration counts, not of speed).

    python3 benchmarks/fluid_scaling.py           # benchmarks/results/fluid_scaling.csv, .png
    python3 benchmarks/fluid_scaling.py --quick   # level 0 only, into fluid_scaling_quick.*
    python3 benchmarks/fluid_scaling.py --case P2-P1 1 iterative   # one case, in this job

Cases already in the CSV are kept (the benchmark resumes); ``--force`` runs them again.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)  # _common

from _common import pyplot, write_csv  # noqa: E402

from vansdem_util.launch import child_env, mpirun  # noqa: E402

RESULTS = os.path.join(HERE, "results")
# DFG 3D-1Z: the FeatFlow benchmark pages' values (Bayraktar, Mierka & Turek 2012)
CD_REF, CL_REF = 6.18533, 0.009401
H, D, U_MEAN = 0.41, 0.1, 0.2  # channel height, cylinder diameter, mean inflow (4/9 of 0.45)
RANKS = 2
# (element, level, preset): in order of size; direct stops where MUMPS outgrows the machine
# (P2-P1 level 1 took 8.3 GB; level 2 has 7.6 times its dofs).  Level 1.5 (sizes / 2^1.5) is
# the fourth level: a whole level 3 has about 7 times level 2's dofs, so P2-P1's iterative
# solve (9.1 GB per rank at level 2) would not fit in 24 GB and P1-P1's (1.5 GB) would come
# close to it
CASES = [("P1-P1", 0, "direct"), ("P1-P1", 0, "iterative"),
         ("P2-P1", 0, "direct"), ("P2-P1", 0, "iterative"),
         ("P1-P1", 1, "direct"), ("P1-P1", 1, "iterative"),
         ("P2-P1", 1, "direct"), ("P2-P1", 1, "iterative"),
         ("P1-P1", 1.5, "direct"), ("P1-P1", 1.5, "iterative"),
         ("P2-P1", 1.5, "iterative"),
         ("P1-P1", 2, "direct"), ("P1-P1", 2, "iterative"),
         ("P2-P1", 2, "iterative")]
# P1-P1's other Schur approximation (solver.schur = "pcd+selfp"), as a preset "iterative:SCHUR"
CASES += [("P1-P1", lv, "iterative:pcd+selfp") for lv in (0, 1, 1.5, 2)]
MPI_CHECK = [("P2-P1", 0, "iterative", n) for n in (1, 2, 4, 8)]
# the device's fluid (fpp_default.toml) at its levels, about 4k to 1e6 tetrahedra; at "finest"
# the iterative preset only: MUMPS took 2.9 GB per rank at "finer" and grows faster than the
# dofs (4x), so it would not fit in 24 GB
DEVICE = [("device", lv, p) for lv in ("coarse", "medium", "fine", "finer")
          for p in ("direct", "iterative")] + [("device", "finest", "iterative")]
COLUMNS = ["element", "level", "preset", "ranks", "status", "cells", "dofs", "newton", "krylov",
           "krylov_per_newton_max", "wall_s", "wall_per_step_s", "mesh_s", "setup_s",
           "peak_rss_gb_per_rank", "cD", "cL", "err_cD", "err_cL"]


def _solver(options, preset: str):
    """``options`` with the preset of a case: "PRESET" or "PRESET:SCHUR"."""
    import dataclasses

    kind, _, schur = preset.partition(":")
    return dataclasses.replace(options, preset=kind, schur=schur or "auto")


def worker(element: str, level: float, preset: str) -> None:
    """Under mpirun: one steady DFG 3D-1Z solve; rank 0 prints its row as JSON."""
    import resource

    import fem_fluid as ff
    from fem_fluid import dolfinx_api as dx
    from meshes.benchmarks import dfg_3d

    comm = dx.MPI.COMM_WORLD
    t0 = time.perf_counter()
    tm = dfg_3d(comm, level=level, order=2 if element == "P2-P1" else 1)
    mesh_s = time.perf_counter() - t0
    bcs = {"inlet": ff.VelocityInlet(profile="parabolic", velocity=0.45), "walls": ff.NoSlip(),
           "cylinder": ff.NoSlip(), "outlet": ff.Outlet()}
    params = ff.FluidParams(density=1.0, viscosity=1e-3, element=element, steady=True,
                            solver=_solver(ff.SolverOptions(rtol=1e-8), preset))
    s = ff.FluidSolver(tm.mesh, tm.facet_tags, tm.facet_names, params, bcs)
    ksp_at = []  # the cumulative Krylov count at each Newton iterate
    s.snes.setMonitor(lambda snes, it, fn: ksp_at.append(snes.getLinearSolveIterations()))
    row = dict(element=element, level=level, preset=preset, ranks=comm.size,
               cells=tm.num_cells(), dofs=s.num_dofs, mesh_s=mesh_s, setup_s=s.setup_s)
    comm.barrier()
    t0 = time.perf_counter()
    try:
        s.solve_steady()
        row["status"] = "converged"
    except ff.FluidError as e:
        row["status"] = f"failed: {e}".replace(",", ";")
    comm.barrier()
    row["wall_s"] = time.perf_counter() - t0
    steps = [b - a for a, b in zip(ksp_at, ksp_at[1:])]
    row.update(newton=s.stats.newton_iterations, krylov=s.stats.linear_iterations,
               krylov_per_newton_max=max(steps, default=0))
    if row["status"] == "converged":
        c = 2 * s.force("cylinder", tm.facet_tags, tm.facet_names) / (U_MEAN**2 * D * H)
        row.update(cD=c[0], cL=c[1], err_cD=c[0] / CD_REF - 1, err_cL=c[1] / CL_REF - 1)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6  # kB on Linux
    row["peak_rss_gb_per_rank"] = comm.allreduce(rss, op=dx.MPI.MAX)
    if comm.rank == 0:
        print("ROW " + json.dumps(row), flush=True)


def worker_device(level: str, preset: str, spinup_steps: int = 5, steps: int = 10) -> None:
    """Under mpirun: the default device scene's fluid alone (P1-P1, realizable k-ε, wall
    functions) on the fpp mesh of ``level``: ``spinup_steps`` steps of the scene's spin-up step
    from rest, then ``steps`` of its coupled step, timed; rank 0 prints its row as JSON."""
    import dataclasses
    import resource

    import fem_fluid as ff
    from coupling.app.scene import load_scene
    from fem_fluid import dolfinx_api as dx
    from meshes import generators

    comm = dx.MPI.COMM_WORLD
    sc = load_scene(os.path.join(os.path.dirname(HERE), "scenes", "fpp_default.toml"))
    t0 = time.perf_counter()
    tm = generators.load("fpp", comm, **dict(sc.mesh.generator_params(), level=level))
    mesh_s = time.perf_counter() - t0
    fp = sc.fluid.params
    params = dataclasses.replace(fp, solver=_solver(fp.solver, preset))
    s = ff.FluidSolver(tm.mesh, tm.facet_tags, tm.facet_names, params, sc.fluid.boundaries)
    row = dict(element="device", level=level, preset=preset, ranks=comm.size,
               cells=tm.num_cells(), dofs=s.num_dofs, mesh_s=mesh_s, setup_s=s.setup_s)
    try:
        for _ in range(spinup_steps):
            s.step(sc.coupling.spinup_dt)
        st0 = dataclasses.replace(s.stats)
        comm.barrier()
        t0 = time.perf_counter()
        for _ in range(steps):
            s.step(fp.dt)
        comm.barrier()
        row.update(status="converged", wall_s=time.perf_counter() - t0,
                   wall_per_step_s=(time.perf_counter() - t0) / steps,
                   newton=s.stats.newton_iterations - st0.newton_iterations,
                   krylov=s.stats.linear_iterations - st0.linear_iterations)
    except ff.FluidError as e:
        row["status"] = f"failed: {e}".replace(",", ";")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e6
    row["peak_rss_gb_per_rank"] = comm.allreduce(rss, op=dx.MPI.MAX)
    if comm.rank == 0:
        print("ROW " + json.dumps(row), flush=True)


def run_case(element, level, preset, ranks, timeout_s):
    kind = ["--device", str(level), preset] if element.startswith("device") else [
        "--case", element, str(level), preset]
    cmd = mpirun(ranks) + [sys.executable, os.path.abspath(__file__), *kind]
    t0 = time.perf_counter()
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, env=child_env(),
                             timeout=timeout_s)
    except subprocess.TimeoutExpired:
        return dict(element=element, level=level, preset=preset, ranks=ranks,
                    status=f"timed out after {timeout_s} s")
    rows = [json.loads(ln[4:]) for ln in out.stdout.splitlines() if ln.startswith("ROW ")]
    if rows:
        return rows[0]
    tail = (out.stderr.strip().splitlines() or ["no output"])[-1][:200].replace(",", ";")
    killed = out.returncode < 0 or out.returncode == 137  # SIGKILL: the kernel's OOM killer
    why = "killed: out of memory?" if killed else "failed"
    return dict(element=element, level=level, preset=preset, ranks=ranks,
                wall_s=time.perf_counter() - t0, status=f"exit {out.returncode} ({why}): {tail}")


def _level(text: str):
    """A mesh level as the CSV writes it: 1 for "1", 1.5 for "1.5"."""
    lv = float(text)
    return int(lv) if lv.is_integer() else lv


def _key(r):
    return (r["element"], str(r["level"]), r["preset"], int(r["ranks"]))


def load(path):
    if not os.path.exists(path):
        return []
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def slope(x, y):
    import numpy as np

    return float(np.polyfit(np.log(x), np.log(y), 1)[0]) if len(x) >= 2 else float("nan")


def plot(rows, path):
    import numpy as np

    plt = pyplot()
    ok = [r for r in rows if r.get("status") == "converged" and int(r["ranks"]) == RANKS]
    fig, ax = plt.subplots(2, 2, figsize=(12, 9))
    ax = ax.ravel()
    for element, marker in (("P1-P1", "o"), ("P2-P1", "s")):
        for preset, ls in (("direct", "--"), ("iterative", "-"), ("iterative:pcd+selfp", ":")):
            rr = sorted((r for r in ok if r["element"] == element and r["preset"] == preset),
                        key=lambda r: int(r["dofs"]))
            if not rr:
                continue
            n = np.array([float(r["dofs"]) for r in rr])
            t = np.array([float(r["wall_s"]) for r in rr])
            m = np.array([float(r["peak_rss_gb_per_rank"]) for r in rr])
            e = np.array([abs(float(r["err_cD"])) for r in rr])
            lab = f"{element} {preset}"
            ax[0].loglog(t, e, ls, marker=marker, label=lab)
            ax[1].loglog(n, t, ls, marker=marker, label=f"{lab} (slope {slope(n, t):.2f})")
            ax[2].loglog(n, m, ls, marker=marker, label=f"{lab} (slope {slope(n, m):.2f})")
    for preset, ls in (("direct", "--"), ("iterative", "-")):
        rr = sorted((r for r in ok if r["element"] == "device" and r["preset"] == preset),
                    key=lambda r: int(r["dofs"]))
        if rr:
            n = np.array([float(r["dofs"]) for r in rr])
            t = np.array([float(r["wall_per_step_s"]) for r in rr])
            ax[3].loglog(n, t, ls, marker="^", label=f"{preset} (slope {slope(n, t):.2f})")
    ax[3].set(xlabel="dofs", ylabel="wall time per coupled step [s]",
              title="device fluid (fpp_default: P1-P1, k-ε), steps of dt_f")
    ax[0].set(xlabel="wall time of the solve [s]", ylabel="|cD / cD_ref - 1|",
              title="work-precision, DFG 3D-1Z")
    ax[1].set(xlabel="dofs", ylabel="wall time [s]", title=f"cost ({RANKS} ranks)")
    ax[2].set(xlabel="dofs", ylabel="peak memory per rank [GB]", title="memory")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", nargs=3, metavar=("ELEMENT", "LEVEL", "PRESET"))
    ap.add_argument("--device", nargs=2, metavar=("LEVEL", "PRESET"))
    ap.add_argument("--quick", action="store_true", help="level 0 only")
    ap.add_argument("--force", action="store_true", help="rerun cases already in the CSV")
    ap.add_argument("--timeout", type=float, default=4 * 3600, help="per case [s]")
    a = ap.parse_args()
    if a.case:
        worker(a.case[0], _level(a.case[1]), a.case[2])
        return
    if a.device:
        worker_device(*a.device)
        return
    name = "fluid_scaling_quick" if a.quick else "fluid_scaling"
    csv_path = os.path.join(RESULTS, name + ".csv")
    plan = [(e, lv, p, RANKS) for e, lv, p in CASES if not a.quick or lv == 0]
    plan += [c for c in MPI_CHECK if c not in plan and (not a.quick or c[3] <= 2)]
    plan += [(e, lv, p, RANKS) for e, lv, p in DEVICE if not a.quick or lv == "coarse"]
    plan = [(e, str(lv), p, r) for e, lv, p, r in plan]
    rows = [] if a.force else load(csv_path)
    done = {_key(r) for r in rows}
    for k, case in enumerate(plan, 1):
        if case in done:
            continue
        print(f"[fluid_scaling] {k}/{len(plan)}: {case[0]} level {case[1]} {case[2]} on "
              f"{case[3]} rank(s) ...", flush=True)
        r = run_case(*case, a.timeout)
        print(f"[fluid_scaling]   {r.get('status')}: {r.get('dofs', '?')} dofs, "
              f"{float(r.get('wall_s', 0)):.1f} s, Newton {r.get('newton', '?')}, Krylov "
              f"{r.get('krylov', '?')}, {r.get('peak_rss_gb_per_rank', '?')} GB/rank, "
              f"cD {r.get('cD', '?')}", flush=True)
        rows = [x for x in rows if _key(x) != case] + [r]
        write_csv(csv_path, rows, COLUMNS)
        plot(rows, os.path.join(RESULTS, name + ".png"))


if __name__ == "__main__":
    main()
