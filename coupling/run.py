"""Run a scene: mesh, fluid solver, time loop, output, summary.

Fluid-only scenes run here; scenes with ``[particles]`` and ``[coupling]`` go to
:mod:`coupling.coupled_run`.  This module is what ``vansdem run`` calls.
"""

from __future__ import annotations

import csv
import io as _io
import os
import sys
import time

import numpy as np

import fem_fluid
from fem_fluid import FluidError
from fem_fluid import _dolfinx as dx
from fem_fluid.io import FieldOutput, write_atomic, write_json_atomic
from fem_fluid.probe import PointProbe, SectionProbe
from meshes import generators
from meshes.load import from_msh

from .interrupt import Interrupted, StopSignals, signal_name
from .postprocess import strouhal
from .scene import Scene, SceneError, check_dimensions, check_tags


def build_mesh(sc: Scene, comm):
    m = sc.mesh
    if m.generator:
        return generators.load(m.generator, comm, **m.generator_params())
    return from_msh(m.file, comm, gdim=m.dim)


class _Recorder:
    """Force and probe time series as CSV: appended at each output (:meth:`flush`), so an
    interrupted or killed run keeps its rows up to the last output, and written whole into a
    checkpoint (:meth:`write`)."""

    def __init__(self, sc: Scene, solver, tm, comm):
        self.sc, self.solver, self.tm = sc, solver, tm
        fs = sc.fluid.forces
        self.scale = None
        if fs is not None:
            self.scale = 2.0 / (sc.fluid.params.density * fs.reference_velocity**2 * fs.reference_area)
        pr = sc.fluid.probes
        self.probe = PointProbe(tm.mesh, pr.points) if pr and pr.points else None
        if self.probe is not None and len(self.probe.missing):
            j = int(self.probe.missing[0])
            raise SceneError(f"fluid.probes.points[{j}] = {list(pr.points[j])}: outside the mesh "
                             f"({len(self.probe.missing)} of {len(pr.points)} probe points are)")
        self.sections = []
        for i, (axis, value) in enumerate(pr.sections if pr else ()):
            try:
                self.sections.append(SectionProbe(tm.mesh, axis, value))
            except ValueError as e:
                raise SceneError(f"fluid.probes.sections[{i}]: {e}") from None
        self.rows: list[dict] = []
        self._flushed = 0  # rows in the streamed file
        self._columns: list[str] | None = None  # its header

    def restart(self, rows: list[dict]) -> None:
        """Continue from the rows of a checkpoint: the next flush rewrites the file with them
        (dropping what a run past the checkpoint had appended)."""
        self.rows = rows
        self._flushed, self._columns = 0, None

    def record(self, t: float) -> dict:
        row = {"t": t}
        if self.scale is not None:
            F = self.solver.force(self.sc.fluid.forces.boundary, self.tm.facet_tags, self.tm.facet_names)
            for i, c in enumerate("xyz"[: len(F)]):
                row[f"F{c}"] = F[i]
            row["cD"] = self.scale * F[0]
            row["cL"] = self.scale * F[1]
        pressure = self.solver.pressure() if self.probe is not None or self.sections else None
        if self.probe is not None:
            p = self.probe(pressure)[:, 0]
            U = np.linalg.norm(self.probe(self.solver.velocity()), axis=1)
            for i, val in enumerate(p):
                row[f"p{i}"] = val
            for i, val in enumerate(U):
                row[f"U{i}"] = val
            pd = self.sc.fluid.probes.pressure_difference
            if pd:
                row["dp"] = p[pd[0]] - p[pd[1]]
        if self.sections:
            ps = [sec(pressure) for sec in self.sections]
            for i, val in enumerate(ps):
                row[f"ps{i}"] = val
            sd = self.sc.fluid.probes.section_difference
            if sd:
                row["dp_section"] = ps[sd[0]] - ps[sd[1]]
        for tag in self.sc.fluid.probes.boundary_forces if self.sc.fluid.probes else ():
            F = self.solver.force(tag, self.tm.facet_tags, self.tm.facet_names)
            for i, c in enumerate("xyz"[: len(F)]):
                row[f"F_{tag}_{c}"] = F[i]
        fluxes = self.sc.fluid.probes.fluxes if self.sc.fluid.probes else ()
        for name in fluxes:
            row[f"Q_{name}"] = self.solver.flux(name, self.tm.facet_tags, self.tm.facet_names)
        if len(fluxes) > 1:
            row["Q_net"] = sum(row[f"Q_{name}"] for name in fluxes)
            if self.solver.alpha is not None:  # the storage term of the fluid's volume balance
                row["V_fluid"] = self.solver.fluid_volume()
        self.rows.append(row)
        return row

    @staticmethod
    def _csv(rows, columns, header: bool) -> str:
        buf = _io.StringIO()
        w = csv.DictWriter(buf, fieldnames=columns)
        if header:
            w.writeheader()
        for r in rows:
            w.writerow({k: f"{v:.12g}" for k, v in r.items()})
        return buf.getvalue()

    def write(self, path: str, comm) -> None:
        """All rows into ``path``, atomically (rank 0)."""
        if comm.rank != 0 or not self.rows:
            return
        columns = list(dict.fromkeys(k for r in self.rows for k in r))  # a row may add some
        write_atomic(path, self._csv(self.rows, columns, True))

    def flush(self, path: str, comm) -> None:
        """Append the rows recorded since the last flush to ``path`` (rank 0); the whole file
        is rewritten, atomically, when it is new or a row brings a column."""
        if comm.rank != 0 or len(self.rows) == self._flushed:
            return
        columns = list(dict.fromkeys(k for r in self.rows for k in r))
        if columns != self._columns or not os.path.exists(path):
            self.write(path, comm)
            self._columns = columns
        else:
            with open(path, "a") as f:
                f.write(self._csv(self.rows[self._flushed:], columns, False))
                f.flush()
                os.fsync(f.fileno())
        self._flushed = len(self.rows)


class CourantCheck:
    """The cell Courant number |u| dt / h (:meth:`fem_fluid.FluidSolver.courant`) of the first
    fluid steps and at each output, against ``scene.courant_max``: the implicit step stays
    stable above it, but a front or an eddy then crosses several cells a step unresolved.  A
    warning once, or with ``courant_check = "refuse"`` exit 2; the largest value seen goes into
    the summary (``courant_max_seen``).  Not in a coupled scene's spin-up: a march to the
    developed flow, whose large steps (``coupling.spinup_dt``) are meant."""

    FIRST = 5  # steps checked at the start

    def __init__(self, sc: Scene, say):
        self.limit, self.mode, self.say = sc.scene.courant_max, sc.scene.courant_check, say
        self.seen = 0.0
        self._left = self.FIRST
        self._warned = False

    def __call__(self, solver, output: bool = False) -> None:
        """After a step (collective)."""
        if self.mode == "off" or not (output or self._left > 0):
            return
        self._left -= 1
        c = solver.courant()
        self.seen = max(self.seen, c)
        if c <= self.limit:
            return
        msg = (f"t = {solver.t:.5g}: the cell Courant number |u| dt / h reached {c:.3g} (dt = "
               f"{solver._dt_prev:.4g} s), above scene.courant_max = {self.limit:g}")
        if self.mode == "refuse":
            raise SceneError(f"scene.courant_max = {self.limit:g}: {msg}; reduce fluid.dt, or "
                             "raise courant_max")
        if not self._warned:
            self.say(f"[vansdem] warning: {msg}: a front crosses {c:.0f} cells a step "
                     "unresolved; reduce fluid.dt, or set scene.courant_check = 'refuse' to stop "
                     "such a run")
            self._warned = True


def share_cores(comm, groups: int = 1) -> int:
    """Numba threads per rank: the cores of this node divided among its ranks (and among
    ``groups`` such jobs side by side, e.g. pytest-xdist's workers), unless
    ``NUMBA_NUM_THREADS`` says otherwise.  Two ranks each spinning up a thread per core made the
    DEM 25x slower on 2 cores (OpenMP threads busy-wait for the cores the other rank holds)."""
    import numba

    if "NUMBA_NUM_THREADS" in os.environ:
        return numba.get_num_threads()
    local = comm.Split_type(dx.MPI.COMM_TYPE_SHARED).size * max(1, groups)
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    n = max(1, min(numba.config.NUMBA_NUM_THREADS, (cores or 1) // local))
    numba.set_num_threads(n)
    return n


def _make_output(out: str, key: str, scene_path: str, comm) -> None:
    """The output folder with the run's own copy of the scene (reports and reruns need not
    find the original); a folder that cannot be made is named on every rank (collective)."""
    err = None
    if comm.rank == 0:
        try:
            if os.path.exists(out) and not os.path.isdir(out):
                raise NotADirectoryError(0, "an existing file, not a folder")
            os.makedirs(out, exist_ok=True)
            with open(scene_path, encoding="utf-8") as f:
                write_atomic(os.path.join(out, "scene.toml"), f.read())
        except OSError as e:
            err = f"{key} = {out!r}: cannot write results there ({e.strerror or e})"
    err = comm.bcast(err, root=0)
    if err:
        raise SceneError(err)


def run_scene(sc: Scene, output_dir: str | None = None, comm=None, log=print,
              restart: str | None = None, allow_changed=()) -> dict:
    """Run ``sc``; returns the summary (also written to ``<output_dir>/summary.json``).
    ``restart``: a checkpoint directory of an earlier run of the same (coupled) scene;
    ``allow_changed``: scene keys (or tables) that may differ from the checkpoint's."""
    comm = comm or dx.MPI.COMM_WORLD
    out = output_dir or sc.output_dir
    say = log if comm.rank == 0 else (lambda *a, **k: None)
    wall0 = time.perf_counter()
    _make_output(out, "-o/--output" if output_dir else "scene.output_dir", sc.path, comm)

    t0 = time.perf_counter()
    tm = build_mesh(sc, comm)
    t_mesh = time.perf_counter() - t0
    check_tags(sc, tm.facet_names)
    check_dimensions(sc, tm.mesh.geometry.dim)
    say(f"[vansdem] {sc.scene.name}: mesh {tm.num_cells()} cells ({t_mesh:.1f} s), "
        f"{comm.size} rank(s), DOLFINx {dx.dolfinx.__version__}")

    fl = sc.fluid
    if restart and sc.particles is None:
        raise SceneError(f"--restart {restart}: only coupled scenes write checkpoints")
    if sc.particles is not None:
        from .coupled_run import run_coupled

        say(f"[vansdem] DEM: {share_cores(comm)} numba thread(s) per rank")
        summary = {"scene": sc.scene.name, "scene_file": os.path.abspath(sc.path),
                   "dolfinx": dx.dolfinx.__version__, "ranks": comm.size,
                   "cells": tm.num_cells(), "element": fl.params.element, "wall_mesh_s": t_mesh}
        return run_coupled(sc, tm, out, comm, say, _Recorder(sc, None, tm, comm), summary, wall0,
                           restart=restart, allow_changed=allow_changed)
    solver = fem_fluid.FluidSolver(tm.mesh, tm.facet_tags, tm.facet_names, fl.params, fl.boundaries)
    say(f"[vansdem] fluid: {fl.params.element}, {solver.num_dofs} dofs, solver preset "
        f"'{solver.preset}', set-up {solver.setup_s:.1f} s")
    fields = FieldOutput(solver, os.path.join(out, "fields"))
    rec = _Recorder(sc, solver, tm, comm)
    summary: dict = {"scene": sc.scene.name, "scene_file": os.path.abspath(sc.path),
                     "dolfinx": dx.dolfinx.__version__, "ranks": comm.size,
                     "cells": tm.num_cells(), "dofs": solver.num_dofs,
                     "element": fl.params.element, "preset": solver.preset,
                     "wall_mesh_s": t_mesh, "wall_setup_s": solver.setup_s}

    hist = os.path.join(out, "history.csv")
    summary["status"] = "finished"
    courant = CourantCheck(sc, say)
    done = 0  # transient steps finished
    try:
        if fl.params.steady:
            its = solver.solve_steady()
            fields.write(0.0)
            row = rec.record(0.0)
            say(f"[vansdem] steady solve: {its} Newton iterations, {solver.stats.wall_s:.2f} s")
            summary.update({k: v for k, v in row.items() if k != "t"})
        else:
            end = sc.scene.end_time
            dt = fl.params.dt
            n_steps = int(round(end / dt))
            out_every = (max(1, int(round(sc.scene.output_interval / dt)))
                         if sc.scene.output_interval > 0 else 0)
            fields.write(0.0)
            last_print = time.perf_counter()
            with StopSignals(comm) as stop:
                for n in range(1, n_steps + 1):
                    its = solver.step(dt)
                    done = n
                    courant(solver, output=bool(out_every and n % out_every == 0))
                    row = rec.record(solver.t)
                    if out_every and n % out_every == 0:
                        fields.write(solver.t)
                        rec.flush(hist, comm)
                    now = time.perf_counter()
                    if now - last_print >= sc.scene.progress_interval or n == n_steps:
                        el = now - wall0
                        eta = el / n * (n_steps - n)
                        extra = "".join(f", {k} {row[k]:.5g}" for k in ("cD", "cL") if k in row)
                        say(f"[vansdem] step {n}/{n_steps} t = {solver.t:.5g}: {its} Newton "
                            f"its{extra} | elapsed {el:.0f} s, ETA {eta:.0f} s")
                        sys.stdout.flush()
                        last_print = now
                    stop.check()
            if not out_every or n_steps % out_every:
                fields.write(solver.t)
            summary.update(_transient_summary(sc, rec.rows, end))
            summary.update(steps=n_steps, courant_max_seen=courant.seen)
    except (Interrupted, FluidError) as e:
        if isinstance(e, Interrupted):
            summary.update({"status": "interrupted", "signal": signal_name(e.signum)})
            if done and not (fl.params.steady or (out_every and done % out_every == 0)):
                fields.write(solver.t)  # the state it stopped at
        else:
            summary.update({"status": "diverged", "reason": str(e)})
        summary.update({"steps": done, "end_time": solver.t})
        _close_fluid_run(solver, fields, rec, hist, summary, sc, comm, wall0, out)
        raise
    summary["end_time"] = solver.t
    _close_fluid_run(solver, fields, rec, hist, summary, sc, comm, wall0, out)
    return summary


def _transient_summary(sc: Scene, rows: list[dict], end: float) -> dict:
    """Extremes of the force coefficients and Δp over the second half, and the Strouhal
    number."""
    ts = {k: np.array([r[k] for r in rows]) for k in rows[0]}
    out = {}
    half = ts["t"] >= 0.5 * end
    for k in ("cD", "cL", "dp"):
        if k in ts:
            out[f"{k}_max"] = float(ts[k][half].max())
            out[f"{k}_min"] = float(ts[k][half].min())
    if "cL" in ts and sc.fluid.forces is not None:
        fs = sc.fluid.forces
        out["St"] = strouhal(ts["t"], ts["cL"], fs.length, fs.reference_velocity,
                             t_from=0.5 * end)
    return out


def _close_fluid_run(solver, fields, rec, hist, summary, sc, comm, wall0, out) -> None:
    """What every end of a fluid run writes: the last history rows, the solver's counters and
    wall times, the turbulence model's wall diagnostics, ``summary.json``."""
    fields.close()
    rec.flush(hist, comm)
    st = solver.stats
    summary.update({"newton_iterations": st.newton_iterations,
                    "linear_iterations": st.linear_iterations, "solves": st.solves,
                    "jacobian_retries": st.jacobian_retries, "step_halvings": st.step_halvings,
                    "wall_solve_s": st.wall_s, "wall_total_s": time.perf_counter() - wall0,
                    "fields": os.path.abspath(fields.filename), "history": os.path.abspath(hist)})
    ke = solver.turbulence
    if ke is not None:
        names = [n for n, _, _ in solver.bc.wall_functions]
        summary.update({"turbulence": sc.fluid.params.turbulence,
                        "turbulence_floored_dofs": ke.floored,
                        "y_star": {names[i]: {"min": lo, "mean": m, "max": hi}
                                   for i, (lo, m, hi) in ke.y_star().items()}})
    if comm.rank == 0:
        write_json_atomic(os.path.join(out, "summary.json"), summary)
