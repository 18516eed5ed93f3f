"""ParaView output of the fluid fields, and atomic file writes."""

from __future__ import annotations

import json
import os
import tempfile

import numpy as np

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


def file_mode() -> int:
    """The mode a new file gets under the user's umask (``mkstemp`` makes its files 0600, which
    would stay on the results after the rename)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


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
        os.chmod(tmp, file_mode())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def strict_json(value):
    """``value`` with what JSON cannot hold made JSON: NaN and ±inf become null (Python's json
    would write NaN/Infinity, which no strict reader takes), numpy scalars and arrays plain
    numbers and lists."""
    if isinstance(value, dict):
        return {str(k): strict_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [strict_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return strict_json(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if np.isfinite(value) else None
    return value


def write_json_atomic(path: str, data) -> None:
    write_atomic(path, json.dumps(strict_json(data), indent=2, allow_nan=False) + "\n")
