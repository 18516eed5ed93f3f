"""The only module that knows which DOLFINx it runs on.

Supported: 0.5.2 (Debian 12), 0.9 (Debian 13), 0.11 (PyPI wheel ``dolfinx-solver-real``).
The map of differences is ``shared/notes/dolfinx-versions.md``; every function here hides one row
of it behind a signature that is the same on all three.  Nothing else in vansdem looks at
``dolfinx.__version__``.

Import order matters for the 0.11 wheel: ``dolfinx_solver`` (or at least ``mpi4py``) must be
imported before ``petsc4py``/``dolfinx``, so this module does that first and every vansdem module
that needs DOLFINx imports it from here.
"""

from __future__ import annotations

import os

# PT-Scotch partitions with several threads by default and then cuts the same mesh differently
# from one load to the next (Debian 12's and 13's DOLFINx use it): one thread makes a partition,
# and with it a parallel run, repeatable
os.environ.setdefault("SCOTCH_PTHREAD_NUMBER", "1")
# processes that share the cores (MPI ranks, pytest-xdist's workers): an idle OpenMP (GOMP)
# worker spins after each parallel region and takes the core another process needs
# (docs/platforms.md); libgomp reads this when it loads, with DOLFINx
if (int(os.environ.get("OMPI_COMM_WORLD_SIZE") or os.environ.get("PMI_SIZE") or 1) > 1
        or "PYTEST_XDIST_WORKER" in os.environ):
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

try:  # the 0.11 wheel orders its MPI ahead of the compiled bindings
    import dolfinx_solver  # noqa: F401
except ImportError:
    pass

# MPI before petsc4py, both before DOLFINx
from mpi4py import MPI  # noqa: E402,F401
from petsc4py import PETSc  # noqa: E402

# isort: split
import dolfinx  # noqa: E402
import dolfinx.fem  # noqa: E402
import dolfinx.fem.petsc  # noqa: E402
import dolfinx.geometry  # noqa: E402
import dolfinx.io  # noqa: E402
import numpy as np  # noqa: E402
import ufl  # noqa: E402

from .errors import FluidError  # noqa: E402

__all__ = [
    "MPI", "PETSc", "ScalarType", "VERSION", "HAS_ADIOS2",
    "cpp_mesh", "geometry_degree", "element", "mixed_element", "functionspace", "collapse",
    "element_degree",
    "form", "one_subdomain_data", "interpolation_points", "expression", "petsc_vec",
    "create_vector", "create_matrix",
    "assemble_matrix", "assemble_vector", "apply_lifting", "set_bc", "scatter_reverse_add",
    "bb_tree", "compute_collisions_points", "cell_dofs", "model_to_mesh", "field_writer",
]

VERSION: tuple[int, int] = tuple(int(v) for v in dolfinx.__version__.split(".")[:2])
if VERSION < (0, 5) or VERSION > (0, 11):  # pragma: no cover - refuse what was never checked
    raise ImportError(
        f"vansdem supports DOLFINx 0.5.2, 0.9 and 0.11; found {dolfinx.__version__}"
    )
_MODERN = VERSION >= (0, 7)  # basix.ufl elements, fem.functionspace, bb_tree
_KIND = VERSION >= (0, 10)  # create_vector(V), io.gmsh, interpolation_points property

ScalarType = PETSc.ScalarType
HAS_ADIOS2: bool = bool(getattr(dolfinx.io, "has_adios2", False)) and hasattr(dolfinx.io,
                                                                              "VTXWriter")

if _MODERN:
    import basix.ufl


# --- mesh ---------------------------------------------------------------------------------------
def cpp_mesh(msh):
    """The C++ mesh object behind a Python ``Mesh`` (``_mesh`` on Debian's patched 0.5.2)."""
    for name in ("_cpp_object", "_mesh"):
        if hasattr(msh, name):
            return getattr(msh, name)
    return msh


def geometry_degree(msh) -> int:
    """Polynomial degree of the coordinate map (2 for a curved, second-order gmsh mesh)."""
    g = msh.geometry
    return int(g.cmaps[0].degree if hasattr(g, "cmaps") else g.cmap.degree)


# --- elements and spaces --------------------------------------------------------------------------
def element(family: str, msh, degree: int, shape: tuple[int, ...] | None = None,
            discontinuous: bool = False):
    """A Lagrange-type element: scalar when ``shape`` is None, else vector (``shape=(gdim,)``) or
    tensor (``shape=(gdim, gdim)``)."""
    if _MODERN:
        return basix.ufl.element(family, msh.basix_cell(), degree, shape=shape,
                                 discontinuous=discontinuous)
    fam = "DG" if discontinuous else family
    if shape is None:
        return ufl.FiniteElement(fam, msh.ufl_cell(), degree)
    if len(shape) == 2:
        return ufl.TensorElement(fam, msh.ufl_cell(), degree, shape=tuple(shape))
    return ufl.VectorElement(fam, msh.ufl_cell(), degree, dim=shape[0])


def mixed_element(elements):
    return basix.ufl.mixed_element(list(elements)) if _MODERN else ufl.MixedElement(list(elements))


def functionspace(msh, elem):
    return dolfinx.fem.functionspace(msh, elem) if _MODERN else dolfinx.fem.FunctionSpace(msh, elem)


def collapse(sub):
    """The collapsed space of a subspace and its dofs' local indices in the parent, as a flat
    integer array (0.11 returns the map as an array of shape (1, n))."""
    V, to_parent = sub.collapse()
    return V, np.asarray(to_parent, dtype=np.int64).reshape(-1)


def element_degree(V) -> int:
    return int(V.element.basix_element.degree)


# --- forms and expressions ------------------------------------------------------------------------
def one_subdomain_data(ufl_form):
    """``ufl_form`` with every integral of a type on one ``subdomain_data`` object: DOLFINx 0.9
    asserts that they share it (``fem/forms.py``: ``all(d is data[0] for d in data)``), so a
    form may not mix ``ufl.ds`` with ``ds(tag)`` of a MeshTags there; 0.5 and 0.11 accept it.
    A data-less integral takes its type's tags, which changes nothing it integrates (an
    ``everywhere`` integral's entities never come from the tags; 0.5, 0.9 and 0.11 alike).  Two
    different tag objects in one integral type are refused."""
    data: dict[str, object] = {}
    for itg in ufl_form.integrals():
        d = itg.subdomain_data()
        if d is None:
            continue
        kind = itg.integral_type()
        if data.setdefault(kind, d) is not d:
            raise FluidError(f"form: its {kind} integrals use two different subdomain_data "
                             "(MeshTags) objects; DOLFINx 0.9 needs one per integral type: "
                             "build one ufl.Measure per mesh and tag set and use it throughout")
    if all(itg.subdomain_data() is data.get(itg.integral_type())
           for itg in ufl_form.integrals()):
        return ufl_form
    return ufl.Form([itg.reconstruct(subdomain_data=data.get(itg.integral_type()))
                     for itg in ufl_form.integrals()])


def form(ufl_form, jit_options: dict | None = None, form_compiler_options: dict | None = None):
    """Compile a UFL form (the keyword names changed from ``*_params`` to ``*_options`` in 0.6;
    the integrals' subdomain data are unified first, see :func:`one_subdomain_data`)."""
    if isinstance(ufl_form, ufl.Form):
        ufl_form = one_subdomain_data(ufl_form)
    if VERSION >= (0, 6):
        return dolfinx.fem.form(ufl_form, jit_options=jit_options,
                                form_compiler_options=form_compiler_options)
    return dolfinx.fem.form(ufl_form, jit_params=jit_options or {},
                            form_compiler_params=form_compiler_options or {})


def interpolation_points(V):
    pts = V.element.interpolation_points
    return pts() if callable(pts) else pts


def expression(expr, V):
    """A compiled UFL expression that ``Function.interpolate`` accepts, for space ``V``."""
    return dolfinx.fem.Expression(expr, interpolation_points(V))


# --- PETSc objects and assembly -------------------------------------------------------------------
def petsc_vec(u) -> PETSc.Vec:
    """The PETSc vector that shares memory with ``u.x`` (``u.vector`` before 0.8)."""
    return u.x.petsc_vec if hasattr(u.x, "petsc_vec") else u.vector


def create_vector(L) -> PETSc.Vec:
    """A PETSc vector laid out for the compiled linear form ``L``."""
    if _KIND:
        return dolfinx.fem.petsc.create_vector(L.function_spaces)
    return dolfinx.fem.petsc.create_vector(L)


def create_matrix(a) -> PETSc.Mat:
    return dolfinx.fem.petsc.create_matrix(a)


def assemble_matrix(A: PETSc.Mat, a, bcs=()) -> PETSc.Mat:
    """Zero ``A``, assemble ``a`` into it with ``bcs`` (unit diagonal on their rows), finalise."""
    A.zeroEntries()
    dolfinx.fem.petsc.assemble_matrix(A, a, list(bcs))
    A.assemble()
    return A


def apply_lifting(b: PETSc.Vec, a, bcs, x0=None, alpha: float = 1.0) -> None:
    """``b -= alpha A (g - x0)`` on rows of ``bcs``; ``alpha`` is passed positionally because its
    keyword was ``scale`` before 0.6."""
    x0 = [x0] if x0 is not None else []
    dolfinx.fem.petsc.apply_lifting(b, [a], [list(bcs)], x0, alpha)


def set_bc(b: PETSc.Vec, bcs, x0=None, alpha: float = 1.0) -> None:
    dolfinx.fem.petsc.set_bc(b, list(bcs), x0, alpha)


def assemble_vector(b: PETSc.Vec, L, a=None, bcs=(), x0=None, alpha: float = 1.0) -> PETSc.Vec:
    """Zero ``b``, assemble ``L``, lift by ``a`` and ``bcs``, accumulate ghosts, set BC rows.

    With ``x0`` and ``alpha=-1`` the BC rows hold ``x0 - g``: the Newton residual convention.
    """
    with b.localForm() as loc:
        loc.set(0.0)
    dolfinx.fem.petsc.assemble_vector(b, L)
    if a is not None and bcs:
        apply_lifting(b, a, bcs, x0, alpha)
    b.ghostUpdate(addv=PETSc.InsertMode.ADD, mode=PETSc.ScatterMode.REVERSE)
    if bcs:
        set_bc(b, bcs, x0, alpha)
    return b


def scatter_reverse_add(u) -> None:
    """Accumulate ghost contributions of ``u.x`` onto owners."""
    mode = dolfinx.la.InsertMode.add if hasattr(dolfinx.la,
                                                "InsertMode") else dolfinx.la.ScatterMode.add
    u.x.scatter_reverse(mode)


# --- geometry -------------------------------------------------------------------------------------
def bb_tree(msh, dim: int, entities=None, padding: float = 0.0):
    if hasattr(dolfinx.geometry, "bb_tree"):
        if entities is None:
            return dolfinx.geometry.bb_tree(msh, dim, padding=padding)
        return dolfinx.geometry.bb_tree(msh, dim, entities=entities, padding=padding)
    return dolfinx.geometry.BoundingBoxTree(msh, dim, entities, padding)


def compute_collisions_points(tree, points: np.ndarray):
    if hasattr(dolfinx.geometry, "compute_collisions_points"):
        return dolfinx.geometry.compute_collisions_points(tree, points)
    return dolfinx.geometry.compute_collisions(tree, points)


def cell_dofs(V) -> np.ndarray:
    """Dofs of every local cell (owned, then ghosts) as an array (num_cells, dofs per cell);
    an AdjacencyList up to 0.6, an array since."""
    dm = V.dofmap.list
    if hasattr(dm, "array"):
        a = dm.array
        return np.asarray(a).reshape(-1, len(dm.links(0)) if dm.num_nodes else 1)
    return np.asarray(dm)


# --- gmsh and output ------------------------------------------------------------------------------
def model_to_mesh(model, comm, rank: int, gdim: int):
    """gmsh model -> ``(mesh, cell_tags, facet_tags)`` on every version."""
    try:
        from dolfinx.io import gmshio as _gmsh  # up to 0.9
    except ImportError:
        from dolfinx.io import gmsh as _gmsh  # 0.10 and later
    out = _gmsh.model_to_mesh(model, comm, rank, gdim=gdim)
    return out[0], out[1], out[2]


def field_writer(comm, path: str, functions):
    """A ParaView writer for ``functions`` (all on one mesh, degree = geometry degree).

    VTX (ADIOS2, ``.bp``) where the build has it, XDMF (``.xdmf``) otherwise.  The returned object
    has ``write(t)`` and ``close()``; ``path`` is given without suffix.
    """
    if HAS_ADIOS2:
        return _VTX(comm, path + ".bp", functions)
    return _XDMF(comm, path + ".xdmf", functions)


class _VTX:
    def __init__(self, comm, filename, functions):
        self.filename = filename
        self._w = dolfinx.io.VTXWriter(comm, filename, list(functions))

    def write(self, t: float) -> None:
        self._w.write(float(t))

    def close(self) -> None:
        self._w.close()


class _XDMF:
    def __init__(self, comm, filename, functions):
        self.filename = filename
        self._functions = list(functions)
        self._f = dolfinx.io.XDMFFile(comm, filename, "w")
        self._f.write_mesh(self._functions[0].function_space.mesh)

    def write(self, t: float) -> None:
        for u in self._functions:
            self._f.write_function(u, float(t))

    def close(self) -> None:
        self._f.close()
