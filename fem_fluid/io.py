"""ParaView output of the fluid fields, and atomic file writes."""

from __future__ import annotations

import json
import os
import tempfile

from . import _dolfinx as dx


class FieldOutput:
    """Velocity and pressure (and k, ε, μ_t with a turbulence model) of a :class:`FluidSolver`
    for ParaView.

    Both are interpolated to Lagrange functions of the mesh's geometry degree (what XDMF requires
    and what VTX shows best), and written to ``path`` + ``.bp`` (VTX, where DOLFINx has ADIOS2)
    or ``.xdmf`` (otherwise).  ``extra``: further Functions (scalar or vector, e.g. the void
    fraction and the particle source of a coupled run), written under their own names.
    """

    def __init__(self, solver, path: str, extra=()):
        msh = solver.msh
        deg = dx.geometry_degree(msh)
        gdim = msh.geometry.dim
        Vo = dx.functionspace(msh, dx.element("Lagrange", msh, deg, shape=(gdim,)))
        Qo = dx.functionspace(msh, dx.element("Lagrange", msh, deg))
        self.solver = solver
        self.u = dx.dolfinx.fem.Function(Vo, name="velocity")
        self.p = dx.dolfinx.fem.Function(Qo, name="pressure")
        out = [self.u, self.p]
        self.turb = []
        if solver.turbulence is not None:  # k, ε and μ_t (interpolated) with a turbulence model
            ke = solver.turbulence
            for src, name in ((ke.k, "k"), (ke.eps, "epsilon"), (ke.mu_t, "mu_t")):
                f = dx.dolfinx.fem.Function(Qo, name=name)
                self.turb.append((f, src))
                out.append(f)
        for src in extra:
            f = dx.dolfinx.fem.Function(Vo if src.ufl_shape else Qo, name=src.name)
            self.turb.append((f, src))
            out.append(f)
        self._w = dx.field_writer(msh.comm, path, out)
        self.filename = self._w.filename

    def write(self, t: float) -> None:
        self.u.interpolate(self.solver.velocity())
        self.p.interpolate(self.solver.pressure())
        for f, src in self.turb:
            f.interpolate(src)
        self._w.write(t)

    def close(self) -> None:
        self._w.close()


def write_atomic(path: str, text: str) -> None:
    """Write ``text`` to ``path`` so that a crash leaves either the old or the new file whole."""
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=os.path.basename(path))
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json_atomic(path: str, data) -> None:
    write_atomic(path, json.dumps(data, indent=2, sort_keys=False, default=float) + "\n")
