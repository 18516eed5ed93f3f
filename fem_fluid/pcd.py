r"""The pressure convection-diffusion (PCD) approximation of the Schur complement of the
Taylor-Hood flow Jacobian, the pressure half of the ``iterative`` preset's field split.

The Jacobian is :math:`[F\;B^T;\,B\;0]`, its Schur complement :math:`S = -BF^{-1}B^T`.  PCD
takes :math:`S^{-1} \approx -M_p^{-1}F_pA_p^{-1}`, with :math:`F_p` the momentum operator on the
pressure space (Elman, Silvester & Wathen 2014, *Finite Elements and Fast Iterative Solvers*,
2nd ed., ch. 9), applied in the form of Blechta & Řehoř's FENaPack ("BRM1": :math:`A_p` with
zero pressure on the inflow boundary, no diffusion matrix of its own):

.. math:: S^{-1} \approx -\left(M_{\alpha/\mu}^{-1} + M_\alpha^{-1}N_pA_p^{-1}
          + \frac{\rho a_0}{\Delta t}A_p^{-1}\right)

with :math:`M_{\alpha/\mu}` the mass matrix weighted by the void fraction over the effective
viscosity (a spatially varying eddy viscosity stays in it), :math:`N_p` the convection by the
current velocity and :math:`a_0/\Delta t` the BDF weight of the new level.  Without convection
this is Cahouet & Chabard's (1988) preconditioner of the transient Stokes Schur complement, and
steady without convection the viscosity-weighted pressure mass matrix.  The void fraction
weights each operator as it weights the discrete divergence (model A's :math:`\alpha\nabla p`
and :math:`\nabla\cdot(\alpha u)`), so that :math:`S_\alpha \approx \alpha S`.
"""

from __future__ import annotations

import numpy as np
import ufl

from . import _dolfinx as dx
from .linear import make_ksp, petsc_has

PETSc = dx.PETSc
fem = dx.dolfinx.fem


class PressureConvectionDiffusion:
    """A petsc4py ``python`` PC context for the Schur split of a Taylor-Hood solver.

    ``Q``/``Q_to_W``: the collapsed pressure space and its map into the mixed space, whose
    owned dofs (``n_owned_W`` of them) number the split; ``u`` the convecting velocity (a UFL
    expression of the solver's iterate), ``inv_dt`` its BDF weight over the step (None: steady),
    ``inlet_dofs`` the pressure dofs of the inflow boundary (empty: :math:`A_p` is pinned at one
    dof instead).  Inner solvers: ``{prefix}pcd_mass_`` (CG/Jacobi: the Jacobi-scaled P1 mass
    matrix of tetrahedra has a condition number of at most 5, Wathen 1987) and
    ``{prefix}pcd_laplace_`` (one AMG cycle).
    """

    def __init__(self, Q, Q_to_W, n_owned_W: int, rho, mu_eff, alpha, u, inv_dt, inlet_dofs,
                 prefix: str, variable_viscosity: bool):
        comm = Q.mesh.comm
        im = Q.dofmap.index_map
        nq = im.size_local
        # The split numbers the mixed space's owned pressure dofs in their order there; nothing
        # in DOLFINx promises that the collapsed space owns the same ones, so the split's k-th
        # dof is Q's global dof _q_global[k], reached by a scatter
        Q_to_W = np.asarray(Q_to_W)
        mine = np.flatnonzero(Q_to_W < n_owned_W)
        q_local = mine[np.argsort(Q_to_W[mine])]
        ghosts = np.asarray(im.ghosts, dtype=np.int64)
        self._q_global = np.where(q_local < nq, q_local + im.local_range[0],
                                  ghosts[np.maximum(q_local - nq, 0)] if len(ghosts) else 0)
        self._scatter = None  # made at the first application, from the split's vector
        p, q = ufl.TrialFunction(Q), ufl.TestFunction(Q)
        self._coeff_alpha = not isinstance(alpha, (int, float))
        self._m = dx.form(alpha * p * q * ufl.dx)
        self._mv = dx.form(alpha / mu_eff * p * q * ufl.dx) if variable_viscosity else None
        self._a = dx.form(alpha * ufl.inner(ufl.grad(p), ufl.grad(q)) * ufl.dx)
        self._n = dx.form(rho * alpha * ufl.dot(u, ufl.grad(p)) * q * ufl.dx)
        self._mu = mu_eff  # a Constant when the viscosity is uniform
        self._rho = rho
        self._inv_dt = inv_dt
        if len(inlet_dofs) == 0:  # no inflow boundary (a closed domain): pin one dof instead
            first = np.arange(min(1, nq), dtype=np.int32) if comm.rank == 0 else []
            inlet_dofs = np.asarray(first, dtype=np.int32)
        inlet_dofs = np.asarray(inlet_dofs, dtype=np.int32)
        self._bcs = [fem.dirichletbc(fem.Function(Q), inlet_dofs)]
        self._inlet_owned = inlet_dofs[inlet_dofs < nq]
        self.M = dx.create_matrix(self._m)
        self.Mv = dx.create_matrix(self._mv) if self._mv is not None else None
        self.A = dx.create_matrix(self._a)
        self.N = dx.create_matrix(self._n)
        self._assembled = False
        amg = "hypre" if petsc_has("hypre") else "gamg"
        mass = {"ksp_type": "cg", "pc_type": "jacobi", "ksp_rtol": 1e-4, "ksp_max_it": 20}
        self.ksp_m = make_ksp(comm, self.M, prefix + "pcd_mass_", mass)
        self.ksp_mv = (make_ksp(comm, self.Mv, prefix + "pcd_mass_", mass)
                       if self.Mv is not None else None)
        self.ksp_a = make_ksp(comm, self.A, prefix + "pcd_laplace_",
                              {"ksp_type": "preonly", "pc_type": amg})
        self._x, self._y = self.M.createVecs()
        self._t, self._s = self.M.createVecs()

    def update(self) -> None:
        """Assemble the operators at the current velocity (and void fraction): called with each
        new Jacobian."""
        if not self._assembled or self._coeff_alpha:
            dx.assemble_matrix(self.M, self._m)
            dx.assemble_matrix(self.A, self._a, self._bcs)
            self._assembled = True
        if self.Mv is not None:
            dx.assemble_matrix(self.Mv, self._mv)
        dx.assemble_matrix(self.N, self._n)

    # --- the petsc4py python-PC protocol ---------------------------------------------------------
    def setUp(self, pc) -> None:
        if not self._assembled:
            self.update()

    def apply(self, pc, x, y) -> None:
        xq, yq, t, s = self._x, self._y, self._t, self._s
        if self._scatter is None:
            start = x.getOwnershipRange()[0]
            src = PETSc.IS().createStride(x.getLocalSize(), first=start, step=1, comm=x.comm)
            dst = PETSc.IS().createGeneral(self._q_global.astype(PETSc.IntType), comm=x.comm)
            self._scatter = PETSc.Scatter().create(x, src, xq, dst)
        forward, reverse = PETSc.ScatterMode.FORWARD, PETSc.ScatterMode.REVERSE
        insert = PETSc.InsertMode.INSERT_VALUES
        self._scatter.scatter(x, xq, insert, forward)
        s.array[:] = xq.array_r
        s.array[self._inlet_owned] = 0.0  # A_p's zero pressure on the inflow boundary
        self.ksp_a.solve(s, t)  # t = A_p^{-1} x
        self.N.mult(t, s)  # s = N_p A_p^{-1} x
        if self.Mv is None:  # uniform viscosity: one mass solve for both terms
            s.axpy(float(self._mu.value), xq)
            self.ksp_m.solve(s, yq)
        else:
            self.ksp_m.solve(s, yq)
            self.ksp_mv.solve(xq, s)
            yq.axpy(1.0, s)
        c = 0.0 if self._inv_dt is None else float(self._rho.value) * _value(self._inv_dt)
        if c:
            yq.axpy(c, t)
        yq.scale(-1.0)
        self._scatter.scatter(yq, y, insert, reverse)


class SchurSum:
    """The Schur split's python PC for the stabilised P1-P1 pair (``schur = "pcd+selfp"``): PCD's
    inverse plus one AMG cycle on PETSc's selfp matrix (PSPG's block minus B diag(F)⁻¹Bᵀ), a sum
    of inverses as in Cahouet & Chabard (1988), each term carrying what the other misses.

    On DFG 3D-1Z (docs/fluid.md) selfp alone misses the smooth pressure modes, more as the mesh
    is refined, and PCD alone misses PSPG's block; their sum keeps the Krylov count per Newton
    step nearly flat over the levels, where selfp's grows by a third per level.  Both inverses
    are negative (S is), so the sum is taken as it is.  The AMG cycle reads ``{prefix}pc_*``.
    """

    def __init__(self, pcd: PressureConvectionDiffusion, prefix: str):
        self.pcd = pcd
        self._prefix = prefix
        self._amg = None
        self._z = None

    def update(self) -> None:
        self.pcd.update()

    def setUp(self, pc) -> None:
        self.pcd.setUp(pc)
        P = pc.getOperators()[1]  # the selfp matrix
        if self._amg is None:
            self._amg = PETSc.PC().create(P.comm)
            self._amg.setOptionsPrefix(self._prefix)
            self._amg.setType("hypre" if petsc_has("hypre") else "gamg")
            self._amg.setFromOptions()
            self._z = P.createVecLeft()
        self._amg.setOperators(P, P)
        self._amg.setUp()

    def apply(self, pc, x, y) -> None:
        self.pcd.apply(pc, x, y)
        self._amg.apply(x, self._z)
        y.axpy(1.0, self._z)


def _value(c) -> float:
    """The value of a Constant or of a product of Constants (the BDF weight over the step)."""
    if isinstance(c, (int, float)):
        return float(c)
    return float(np.prod([float(k.value) for k in c]))
