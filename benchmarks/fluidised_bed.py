"""Liquid-fluidised bed expansion against Richardson-Zaki, over the superficial velocity.

``scenes/fluidised_bed.toml`` (3840 glass spheres of 0.5 mm in a 1 cm square column of a liquid
with μ = 0.01 Pa s, four-way, Di Felice drag, cells of 94 particle volumes) at U / u_t = 0.1 ...
0.5, each run for 3 s on one rank.  Over the last second: the bed voidage from the bed height
(the surface where 99 % of the centres lie below) against Richardson & Zaki (1954) with Rowe's
(1987) n(Re_t) and against the drag law's own homogeneous equilibrium; the pressure drop over the
bed (probes below the distributor and above the bed, less the hydrostatic part) against the
bed's buoyant weight (with the error of that mean from ten blocks of 0.1 s: the pressure
swings by several times its mean).

    /usr/bin/python3 benchmarks/fluidised_bed.py             # five velocities, ~15 min
    /usr/bin/python3 benchmarks/fluidised_bed.py --quick     # U / u_t = 0.3 only
    /usr/bin/python3 benchmarks/fluidised_bed.py --plot-only

Writes benchmarks/results/fluidised_bed.csv and .png.
"""

from __future__ import annotations

import argparse
import csv
import glob
import math
import os
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

import numpy as np  # noqa: E402
from scipy.optimize import brentq  # noqa: E402

from benchmarks._common import pyplot, write_csv  # noqa: E402
from coupling.forces import di_felice  # noqa: E402
from coupling.postprocess import bed_voidage, read_particles_vtk  # noqa: E402
from coupling.run import run_scene  # noqa: E402
from coupling.scene import load_scene  # noqa: E402
from fem_fluid import _dolfinx as dx  # noqa: E402

RESULTS = os.path.join(HERE, "results")
SCENE = os.path.join(os.path.dirname(HERE), "scenes", "fluidised_bed.toml")
U_SCENE = "velocity = 5.084e-3"
D, RHO_P, RHO, MU, AREA, G = 5e-4, 2500.0, 1000.0, 0.01, 1e-4, 9.81


def _weight() -> float:
    return math.pi / 6 * D**3 * (RHO_P - RHO) * G


def terminal_velocity() -> float:
    """u_t of Di Felice's drag at ε = 1 (model A: drag = buoyant weight)."""
    return brentq(lambda u: di_felice.beta(D, 1.0, u, RHO, MU) * u - _weight(), 1e-9, 10.0)


def richardson_zaki(ratio, u_t: float):
    """ε = (U/u_t)^(1/n), n = (4.7 + 0.41 Re_t^0.75)/(1 + 0.175 Re_t^0.75) (Rowe 1987)."""
    re_t = RHO * D * u_t / MU
    n = (4.7 + 0.41 * re_t**0.75) / (1 + 0.175 * re_t**0.75)
    return np.asarray(ratio, float) ** (1 / n)


def drag_law_equilibrium(U: float) -> float:
    """Homogeneous bed of the drag law: β(ε) U/ε = ε × buoyant weight (model A)."""
    return brentq(lambda e: di_felice.beta(D, e, U / e, RHO, MU) * U / e - e * _weight(),
                  0.2, 0.9999)


def run(ratio: float, u_t: float, out: str) -> dict:
    text = open(SCENE).read()
    if U_SCENE not in text:
        raise SystemExit(f"{SCENE}: expected the inlet line '{U_SCENE}'")
    U = ratio * u_t
    path = os.path.join(out, "bed.toml")
    with open(path, "w") as f:
        f.write(text.replace(U_SCENE, f"velocity = {U:.6e}"))
    sc = load_scene(path)
    t0 = time.perf_counter()
    run_scene(sc, output_dir=os.path.join(out, "run"), comm=dx.MPI.COMM_SELF,
              log=lambda *a, **k: None)
    wall = time.perf_counter() - t0
    m = measure(sc, os.path.join(out, "run"))
    rz = float(richardson_zaki(ratio, u_t))
    return dict(U_over_ut=ratio, U=U, eps=m["eps"], eps_std=m["eps_std"], eps_core=m["eps_core"],
                eps_rz=rz, eps_error=m["eps"] / rz - 1, eps_drag_law=drag_law_equilibrium(U),
                dp_over_weight=m["dp_over_weight"], dp_std_over_weight=m["dp_std_over_weight"],
                dp_sem_over_weight=m["dp_sem_over_weight"], wall_s=wall)


def measure(sc, run_dir: str, window: float = 1.0) -> dict:
    """Over the last ``window`` s of a run of the bed scene ``sc``: the bed voidage from the
    bed height (mean, std over the frames), the core voidage, and the pressure drop over the
    bed less its hydrostatic part, over the buoyant weight (mean, std, error of the mean)."""
    t_end, dt_out = sc.scene.end_time, sc.scene.output_interval
    frames = sorted(glob.glob(os.path.join(run_dir, "particles", "particles_*.vtk")))
    late = [read_particles_vtk(f) for k, f in enumerate(frames)
            if k * dt_out >= t_end - window - 1e-9]
    floor = sc.particles.planes[0]["point"][2]
    beds = [bed_voidage(p["x"][:, 2], p["radius"], AREA, floor) for p in late]
    eps = np.array([b["eps_mean"] for b in beds])
    core = np.array([b["eps_core"] for b in beds])
    with open(os.path.join(run_dir, "history.csv")) as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    dp = np.array([float(r["dp"]) for r in rows])[t >= t_end - window]
    z = [q[2] for q in sc.fluid.probes.points]
    bed_dp = dp - RHO * G * (z[1] - z[0])
    weight = len(late[-1]["x"]) * _weight() / AREA
    # the pressure swings by far more than its mean (α_f steps drive it through ∂α/∂t): the
    # error of the mean from ten blocks
    blocks = np.array([b.mean() for b in np.array_split(bed_dp, 10)])
    return dict(frames=len(late), eps=float(eps.mean()), eps_std=float(eps.std()),
                eps_core=float(core.mean()), dp_over_weight=float(bed_dp.mean() / weight),
                dp_std_over_weight=float(bed_dp.std() / weight),
                dp_sem_over_weight=float(blocks.std(ddof=1) / math.sqrt(len(blocks)) / weight))


def plot(rows, u_t: float, path: str) -> None:
    plt = pyplot()
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4.2))
    r = np.linspace(0.05, 0.6, 100)
    ax.plot(r, richardson_zaki(r, u_t), "k-", lw=1, label="Richardson-Zaki (Rowe's n)")
    ax.plot(r, [drag_law_equilibrium(x * u_t) for x in r], "k--", lw=0.8,
            label="Di Felice homogeneous equilibrium")
    x = [float(q["U_over_ut"]) for q in rows]
    ax.errorbar(x, [float(q["eps"]) for q in rows], yerr=[float(q["eps_std"]) for q in rows],
                fmt="o", label="vansdem: from the bed height")
    ax.plot(x, [float(q["eps_core"]) for q in rows], "s", mfc="none", label="vansdem: core")
    ax.set_xlabel("U / u_t")
    ax.set_ylabel("bed voidage ε")
    ax.legend(fontsize=8)
    bx.errorbar(x, [float(q["dp_over_weight"]) for q in rows],
                yerr=[float(q.get("dp_sem_over_weight") or "nan") for q in rows], fmt="o")
    bx.axhline(1.0, color="k", lw=0.8)
    bx.axhspan(0.98, 1.02, color="0.9", label="±2 %")
    bx.set_ylim(0.85, 1.1)
    bx.legend(fontsize=8)
    bx.set_xlabel("U / u_t")
    bx.set_ylabel("Δp A / buoyant weight (mean over 1 s, ± its error)")
    fig.suptitle("Liquid-fluidised bed, 3840 spheres, four-way (last second of 3 s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--plot-only", action="store_true")
    ap.add_argument("--out", default=RESULTS)
    args = ap.parse_args(argv)
    u_t = terminal_velocity()
    stem = os.path.join(args.out, "fluidised_bed" + ("_quick" if args.quick else ""))
    if args.plot_only:
        with open(stem + ".csv") as f:
            return plot(list(csv.DictReader(f)), u_t, stem + ".png")
    rows = []
    for ratio in ((0.3,) if args.quick else (0.1, 0.2, 0.3, 0.4, 0.5)):
        with tempfile.TemporaryDirectory() as tmp:
            q = run(ratio, u_t, tmp)
        rows.append(q)
        print(f"U/u_t {ratio:.2f}: ε {q['eps']:.3f} ± {q['eps_std']:.3f} "
              f"(core {q['eps_core']:.3f}; "
              f"Richardson-Zaki {q['eps_rz']:.3f}, {100 * q['eps_error']:+.1f} %; drag law "
              f"{q['eps_drag_law']:.3f}), Δp/W {q['dp_over_weight']:.3f}, {q['wall_s']:.0f} s",
              flush=True)
    os.makedirs(args.out, exist_ok=True)
    write_csv(stem + ".csv", rows)
    plot([{k: str(v) for k, v in q.items()} for q in rows], u_t, stem + ".png")


if __name__ == "__main__":
    main()
