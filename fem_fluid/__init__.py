"""fem_fluid: the stabilised finite-element VANS solver of vansdem (DOLFINx + PETSc)."""

from . import _dolfinx  # noqa: F401  (first: orders MPI ahead of petsc4py on the 0.11 wheel)
from .boundary import NoSlip, Outlet, Slip, VelocityInlet, WallFunction  # noqa: F401
from .errors import FluidError  # noqa: F401
from .params import FluidParams, SolverOptions, Stabilisation  # noqa: F401
from .solver import FluidSolver  # noqa: F401
