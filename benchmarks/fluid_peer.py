"""vansdem against OpenFOAM on DFG 2D-1 (Schäfer & Turek 1996): error of cD and cL against the
solve's wall time, both codes in the same run on the same machine, every run on 2 ranks.

OpenFOAM v1912 (Debian's ``openfoam``, installed here when missing): ``simpleFoam`` on the
blockMesh O-grid of ``openfoam_dfg.py`` at 4 levels (n = 16 ... 128 cells per quarter arc),
SIMPLEC, second-order schemes, residuals to 1e-8.  vansdem: the steady Newton solve of
``fluid_dfg.py`` (P1-P1 on straight cells, P2-P1 on curved cells), 4-5 levels.  Relative errors
against cD = 5.57953523384, cL = 0.010618948146.  The ratio of wall times at equal error is
OpenFOAM's time over vansdem's time interpolated (log-log) along vansdem's curve at OpenFOAM's
error.

    /usr/bin/python3 benchmarks/fluid_peer.py            # writes results/fluid_peer.{csv,png,md}
    /usr/bin/python3 benchmarks/fluid_peer.py --quick    # the two coarsest levels of each
    /usr/bin/python3 benchmarks/fluid_peer.py --plot-only
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402

from _common import pyplot, write_csv  # noqa: E402

CD_REF, CL_REF = 5.57953523384, 0.010618948146
RESULTS = os.path.join(HERE, "results")
COLUMNS = ["code", "scheme", "level", "cells", "dofs", "ranks", "wall_s", "cD", "cL", "err_cD",
           "err_cL"]
OPENFOAM_N = (16, 32, 64, 128)
VANSDEM = {"P1-P1": (1, (0, 1, 2, 3, 4)), "P2-P1": (2, (0, 1, 2, 3))}
RANKS = 2


def ensure_openfoam() -> None:
    import openfoam_dfg

    if openfoam_dfg.available():
        return
    cmd = ["apt-get", "install", "-y", "-q", "openfoam"]
    if os.geteuid() != 0:
        if shutil.which("sudo") is None:
            sys.exit("fluid_peer: OpenFOAM is missing and this is not root (no sudo): "
                     "apt-get install openfoam")
        cmd = ["sudo"] + cmd
    print("[fluid_peer] installing Debian's openfoam", flush=True)
    subprocess.run(cmd, check=True, env=dict(os.environ, DEBIAN_FRONTEND="noninteractive"))


def _mpirun() -> list[str]:
    exe = shutil.which("mpirun") or "mpirun"
    out = subprocess.run([exe, "--version"], capture_output=True, text=True).stdout
    if "Open MPI" in out or "OpenRTE" in out:
        return [exe, "--oversubscribe"] + (["--allow-run-as-root"] if os.geteuid() == 0 else [])
    return [exe]


def worker(element: str, level: int) -> None:
    """Under mpirun: one vansdem DFG 2D-1 solve; rank 0 prints its row as JSON."""
    import fluid_dfg
    from fem_fluid import _dolfinx as dx

    comm = dx.MPI.COMM_WORLD
    order = VANSDEM[element][0]
    r = fluid_dfg.run_2d1(comm, element, level, order)
    if comm.rank == 0:
        print("ROW " + json.dumps({k: (float(v) if isinstance(v, (np.floating, float)) else v)
                                   for k, v in r.items()}), flush=True)


def run_vansdem(element: str, level: int) -> dict:
    env = dict(os.environ, PYTHONPATH=os.path.dirname(HERE), OMPI_ALLOW_RUN_AS_ROOT="1",
               OMPI_ALLOW_RUN_AS_ROOT_CONFIRM="1", NUMBA_NUM_THREADS="1")
    p = subprocess.run(_mpirun() + ["-n", str(RANKS), sys.executable, os.path.abspath(__file__),
                                    "--worker", element, str(level)],
                       capture_output=True, text=True, env=env)
    rows = [ln[4:] for ln in p.stdout.splitlines() if ln.startswith("ROW ")]
    if p.returncode != 0 or not rows:
        raise RuntimeError(f"vansdem {element} level {level} failed:\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
    r = json.loads(rows[0])
    return dict(code="vansdem", scheme=element, level=level, cells=r["cells"], dofs=r["dofs"],
                ranks=r["ranks"], wall_s=r["wall_s"], cD=r["cD"], cL=r["cL"],
                err_cD=r["err_cD"], err_cL=r["err_cL"])


def run_openfoam(level: int, n: int, root: str) -> dict:
    import openfoam_dfg

    r = openfoam_dfg.run(os.path.join(root, f"of_n{n}"), n, ranks=RANKS)
    return dict(code="openfoam", scheme="SIMPLEC-linearUpwind", level=level, cells=r["cells"],
                dofs=3 * r["cells"], ranks=RANKS, wall_s=r["wall_s"], cD=r["cD"], cL=r["cL"],
                err_cD=abs(r["cD"] / CD_REF - 1), err_cL=abs(r["cL"] / CL_REF - 1))


def time_at_error(rows: list[dict], key: str, err: float) -> float:
    """Wall time of a curve (rows of one code and scheme) at error ``err``, interpolated
    log-log between the two levels around it; minus the cheapest level's time when every level
    is more accurate than ``err`` (the time at ``err`` is at most that); NaN when no level is
    that accurate."""
    pts = sorted((r[key], r["wall_s"]) for r in rows if r[key] > 0)
    if pts and err > pts[-1][0]:  # even the coarsest level is more accurate: an upper bound
        return -min(t for _, t in pts)
    for (e1, t1), (e2, t2) in zip(pts, pts[1:]):
        if e1 <= err <= e2:
            if e1 == e2:
                return min(t1, t2)
            w = math.log(err / e1) / math.log(e2 / e1)
            return math.exp(math.log(t1) + w * (math.log(t2) - math.log(t1)))
    return float("nan")


def ratios(rows: list[dict]) -> list[dict]:
    """At each OpenFOAM level: its wall time over vansdem's (each scheme) at the same error."""
    of = [r for r in rows if r["code"] == "openfoam"]
    out = []
    for scheme in VANSDEM:
        vd = [r for r in rows if r["code"] == "vansdem" and r["scheme"] == scheme]
        for r in of:
            for key in ("err_cD", "err_cL"):
                t = time_at_error(vd, key, r[key])
                out.append(dict(scheme=scheme, openfoam_level=r["level"], quantity=key[4:],
                                error=r[key], openfoam_s=r["wall_s"], vansdem_s=abs(t),
                                bound=t < 0,
                                ratio=r["wall_s"] / abs(t) if t == t else float("nan")))
    return out


def plot(rows: list[dict], path: str) -> None:
    plt = pyplot()
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    curves = [("openfoam", "SIMPLEC-linearUpwind", "s-", "OpenFOAM simpleFoam (SIMPLEC)"),
              ("vansdem", "P1-P1", "o-", "vansdem P1-P1 (stabilised)"),
              ("vansdem", "P2-P1", "^-", "vansdem P2-P1 (curved cells)")]
    for ax, key, name in zip(axes, ("err_cD", "err_cL"), ("c_D", "c_L")):
        for code, scheme, style, label in curves:
            sel = sorted((r for r in rows if r["code"] == code and r["scheme"] == scheme),
                         key=lambda r: r["level"])
            if sel:
                ax.loglog([r["wall_s"] for r in sel], [max(r[key], 1e-12) for r in sel], style,
                          label=label)
        ax.set_xlabel(f"wall time of the solve on {RANKS} ranks (s)")
        ax.set_ylabel(f"relative error of ${name}$")
        ax.grid(True, which="both", alpha=0.3)
        ax.set_title(f"DFG 2D-1: ${name}$")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def markdown(rows: list[dict], rat: list[dict], path: str) -> None:
    lines = ["# DFG 2D-1: vansdem against OpenFOAM (same machine, same run, 2 ranks)", "",
             "| code | scheme | level | cells | dofs | wall (s) | cD | cL | err cD | err cL |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['code']} | {r['scheme']} | {r['level']} | {r['cells']} | {r['dofs']} | "
                     f"{r['wall_s']:.3g} | {r['cD']:.6f} | {r['cL']:.6f} | {r['err_cD']:.2e} | "
                     f"{r['err_cL']:.2e} |")
    lines += ["", "Wall-time ratio OpenFOAM / vansdem at OpenFOAM's error (>=: vansdem's "
              "coarsest level is already more accurate, so the ratio is at least that; n/a: no "
              "vansdem level is that accurate):", "",
              "| vansdem scheme | OpenFOAM level | quantity | error | OpenFOAM (s) | vansdem (s) | ratio |",
              "|---|---|---|---|---|---|---|"]
    for q in rat:
        vs = "n/a" if q["vansdem_s"] != q["vansdem_s"] else f"{q['vansdem_s']:.3g}"
        ra = "n/a" if q["ratio"] != q["ratio"] else (">= " if q["bound"] else "") + f"{q['ratio']:.3g}"
        lines.append(f"| {q['scheme']} | {q['openfoam_level']} | {q['quantity']} | "
                     f"{q['error']:.2e} | {q['openfoam_s']:.3g} | {vs} | {ra} |")
    with open(path, "w") as f:
        f.write("\n".join(lines) + "\n")


def read_csv(path: str) -> list[dict]:
    with open(path) as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in COLUMNS[2:]:
            r[k] = float(r[k]) if k not in ("level", "cells", "dofs", "ranks") else int(float(r[k]))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the two coarsest levels of each")
    ap.add_argument("--plot-only", action="store_true")
    ap.add_argument("--worker", nargs=2, metavar=("ELEMENT", "LEVEL"), help=argparse.SUPPRESS)
    ap.add_argument("--out", default=RESULTS)
    a = ap.parse_args(argv)
    if a.worker:
        worker(a.worker[0], int(a.worker[1]))
        return 0
    os.makedirs(a.out, exist_ok=True)
    stem = os.path.join(a.out, "fluid_peer_quick" if a.quick else "fluid_peer")
    if a.plot_only:
        rows = read_csv(stem + ".csv")
    else:
        ensure_openfoam()
        rows = []
        root = tempfile.mkdtemp(prefix="fluid_peer_")
        levels = OPENFOAM_N[:2] if a.quick else OPENFOAM_N
        for lev, n in enumerate(levels):
            rows.append(run_openfoam(lev, n, root))
            print(f"[fluid_peer] OpenFOAM n = {n}: {rows[-1]}", flush=True)
        for element, (_, levs) in VANSDEM.items():
            for lev in (levs[:2] if a.quick else levs):
                rows.append(run_vansdem(element, lev))
                print(f"[fluid_peer] vansdem {element} level {lev}: {rows[-1]}", flush=True)
        write_csv(stem + ".csv", rows, COLUMNS, digits=10)
        shutil.rmtree(root, ignore_errors=True)
    rat = ratios(rows)
    plot(rows, stem + ".png")
    markdown(rows, rat, stem + ".md")
    print(open(stem + ".md").read())
    return 0 if converging(rows) else 1


def converging(rows: list[dict]) -> bool:
    """Each curve's cD error falls from its coarsest level to the next (a broken case setup, a
    wrong reference or a parse error would not)."""
    ok = True
    for code, scheme in sorted({(r["code"], r["scheme"]) for r in rows}):
        sel = sorted((r for r in rows if (r["code"], r["scheme"]) == (code, scheme)),
                     key=lambda r: r["level"])
        if len(sel) >= 2 and not sel[1]["err_cD"] < sel[0]["err_cD"]:
            print(f"[fluid_peer] {code} {scheme}: cD error does not fall with the level "
                  f"({sel[0]['err_cD']:.3g} -> {sel[1]['err_cD']:.3g})", file=sys.stderr)
            ok = False
    return ok


if __name__ == "__main__":
    sys.exit(main())
