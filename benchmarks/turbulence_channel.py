"""Turbulent plane channel with k-ε and wall functions: skin friction against Dean's correlation
(Cf = 0.073 Re_b^-0.25, Re_b on the full height 2h and the bulk velocity), against wall time.

Half a channel (symmetry plane at y = h = 1): inlet with U = 1 and 5 % intensity at x = 0,
outlet at x = 30 h, where the flow is developed (60 h gives the same Cf to 0.5 %).  The mesh
starts at the log-law distance δ (one cell height) from the real wall y = 0, as the weak
wall-function formulation assumes (Kuzmin, Mierka & Turek 2007); Re_b and Cf use the bulk
velocity of the computed section.  Cf is read off the wall-function traction between x = 24
and 27 h.  Runs to a pseudo-steady state: 150 BDF1 steps of 0.5 h/U (2.5 flow-throughs).

    python3 benchmarks/turbulence_channel.py            # Re_b 1e4, 3e4, 1e5; 3 meshes; both models
    python3 benchmarks/turbulence_channel.py --quick    # one mesh per Re, standard k-ε

Writes benchmarks/results/turbulence_channel.csv and .png.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))  # _common

import numpy as np  # noqa: E402

from _common import pyplot, write_csv  # noqa: E402

import fem_fluid as ff  # noqa: E402
from fem_fluid import _dolfinx as dx  # noqa: E402
from meshes.benchmarks import box  # noqa: E402

RESULTS = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results")


def dean(re_b: float) -> float:
    return 0.073 * re_b**-0.25


def channel(comm, re_b: float, model: str, ny: int, nx: int = 120, length: float = 30.0,
            steps: int = 150, dt: float = 0.5, delta_plus: float | None = None) -> dict:
    """One developed-channel run.  The computational wall sits at δ from the real one: one cell
    height by default (δ shrinks with the mesh), or, with ``delta_plus``, at the δ whose δ+
    is that number for Dean's friction velocity (δ = δ+ 2h / (Re_b (Cf/2)^½), whatever the
    mesh: the formulation's own parameter, so refining then converges the discrete solution)."""
    h, U = 1.0, 1.0
    if delta_plus is None:
        delta = h / (ny + 1)
    else:
        delta = delta_plus * 2 * h / (re_b * (dean(re_b) / 2) ** 0.5)
    ub = U * (h - delta) / h
    nu = ub * 2 * h / re_b
    tm = box(comm, [0.0, delta], [length, h], [nx, ny])
    wf = ff.WallFunction(distance=delta)
    specs = {"xmin": ff.VelocityInlet(velocity=U, direction=(1.0, 0.0), turbulence_length=0.28),
             "xmax": ff.Outlet(), "ymin": wf, "ymax": ff.Slip()}
    params = ff.FluidParams(density=1.0, viscosity=nu, element="P1-P1", dt=dt, scheme="bdf1",
                            turbulence=model)
    t0 = time.perf_counter()
    s = ff.FluidSolver(tm.mesh, tm.facet_tags, tm.facet_names, params, specs)
    for _ in range(steps):
        s.step()
    wall = time.perf_counter() - t0
    ke = s.turbulence
    # wall traction ρ (u_τ/u⁺) |u| on the wall nodes in the developed part
    X = ke.V.tabulate_dof_coordinates()
    n_own = ke.V.dofmap.index_map.size_local
    sel = np.flatnonzero(np.isclose(X[:n_own, 1], delta) & (X[:n_own, 0] > 0.8 * length)
                         & (X[:n_own, 0] < 0.9 * length))
    speed = dx.dolfinx.fem.Function(ke.V)
    import ufl

    speed.interpolate(dx.expression(ufl.sqrt(ufl.dot(ufl.split(s.w)[0], ufl.split(s.w)[0])),
                                    ke.V))
    ut = s.bc.u_tau.x.array[sel]
    ys = np.maximum(ut * delta / nu, 11.06)
    tau = ut * speed.x.array[sel] / wf.u_plus(ut, nu)
    n = comm.allreduce(len(sel), op=dx.MPI.SUM)
    tau_w = comm.allreduce(float(tau.sum()), op=dx.MPI.SUM) / n
    y_plus = comm.allreduce(float(ys.sum()), op=dx.MPI.SUM) / n
    cf = tau_w / (0.5 * ub**2)
    return dict(model=model, Re_b=re_b, ny=ny, delta=delta, cells=tm.num_cells(), y_plus=y_plus,
                Cf=cf, Cf_dean=dean(re_b), error=cf / dean(re_b) - 1, wall_s=wall,
                floored=ke.floored)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--delta-plus", type=float, default=None,
                    help="hold the wall distance at this δ+ while refining (default: δ = one "
                         "cell height, so δ+ falls with the mesh)")
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    comm = dx.MPI.COMM_WORLD
    cases = {1e4: (6, 12, 24), 3e4: (6, 12, 24), 1e5: (12, 24, 48)}
    if args.delta_plus:  # δ fixed: refine until the wall cell is no larger than δ
        cases = {1e4: (6, 12, 24), 3e4: (6, 12, 24, 48), 1e5: (6, 12, 24, 48, 96)}
    models = ("k-epsilon",) if args.quick else ("k-epsilon", "realizable-k-epsilon")
    rows = []
    for model in models:
        for re_b, nys in cases.items():
            for ny in (nys[:1] if args.quick else nys):
                r = channel(comm, re_b, model, ny, delta_plus=args.delta_plus)
                rows.append(r)
                if comm.rank == 0:
                    print(f"{model:22s} Re_b {re_b:8.0f} ny {ny:3d} y+ {r['y_plus']:6.1f} "
                          f"Cf {r['Cf']:.5f} (Dean {r['Cf_dean']:.5f}, {100 * r['error']:+.1f} %) "
                          f"{r['wall_s']:.1f} s", flush=True)
    if comm.rank:
        return
    os.makedirs(args.out, exist_ok=True)
    sfx = ("_quick" if args.quick else "") + (f"_dplus{args.delta_plus:g}" if args.delta_plus else "")
    write_csv(os.path.join(args.out, f"turbulence_channel{sfx}.csv"), rows)
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    for model, mk in zip(models, "os"):
        for re_b in cases:
            rs = [r for r in rows if r["model"] == model and r["Re_b"] == re_b]
            ax.plot([r["wall_s"] for r in rs], [100 * abs(r["error"]) for r in rs], mk + "-",
                    label=f"{model}, Re_b = {re_b:.0e}")
    ax.axhline(5, color="0.5", ls="--", lw=0.8)
    ax.set_xscale("log")
    ax.set_xlabel("wall time (s, 1 rank)")
    ax.set_ylabel("|Cf / Dean - 1| (%)")
    ax.set_title("Turbulent channel: skin friction against cost")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(args.out, f"turbulence_channel{sfx}.png"), dpi=120)


if __name__ == "__main__":
    main()
