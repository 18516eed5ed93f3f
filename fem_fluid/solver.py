"""FluidSolver: the VANS equations on a mesh, with PETSc SNES/KSP; the only module that touches
PETSc solvers.

One monolithic mixed space (velocity, pressure) keeps assembly identical on every DOLFINx
version.  Each time step (or the steady problem) is one SNES solve: Newton by default (the
stabilisation parameters are frozen at the current iterate, so the Jacobian omits only their
derivative), or Picard (convecting velocity frozen); the linearised schemes take a fixed number
of corrections on the same Jacobian and check them (``_linearised_solve``).  Every option can be
overridden under the prefix ``vansdem_fluid_`` (``vansdem_fluidN_`` for the N-th further solver
in a process).
A diverged solve raises :class:`FluidError` with PETSc's reason.
"""

from __future__ import annotations

import itertools
import time
import weakref
from dataclasses import dataclass, field

import numpy as np
import ufl
import ufl.core.expr

from . import _dolfinx as dx
from . import vans
from .boundary import BoundaryConditions, BoundarySpec
from .errors import FluidError, FluidOptionError, SolveDiverged
from .linear import petsc_has
from .no_penetration import KAPPA_ITERATIVE
from .params import FluidParams

PETSc = dx.PETSc
PETSC_ERR_UNKNOWN_TYPE = 86  # petscerror.h
fem = dx.dolfinx.fem


def _weak(method):
    """``method`` (bound) for PETSc to hold without keeping its object alive.  A SNES keeps its
    callbacks in the C object, and petsc4py built for the limited API (the 0.11 wheel's
    ``PETSc.abi3.so``) shows them to no garbage collector, so solver -> SNES -> bound method ->
    solver was a cycle never collected: each FluidSolver lived until exit with its MPI
    communicators, and a long process (the test suite) ran out of them (MPICH aborts, or
    DOLFINx's ``locate_dofs_topological`` raises std::length_error)."""
    ref = weakref.WeakMethod(method)
    name = method.__name__

    def call(*args):
        bound = ref()
        if bound is None:
            raise FluidError(f"{name}: the FluidSolver of this SNES no longer exists")
        return bound(*args)

    return call


def _reason_name(enum, value: int) -> str:
    names = {v: k for k, v in vars(enum).items() if isinstance(v, int) and not k.startswith("_")}
    return names.get(value, str(value))


@dataclass
class SolveStats:
    solves: int = 0
    newton_iterations: int = 0
    linear_iterations: int = 0
    wall_s: float = 0.0
    jacobian_retries: int = 0  # lagged-Jacobian steps redone with fresh Jacobians
    step_halvings: int = 0  # failed steps redone as two half steps
    newton_steps: int = 0  # steps of a linearised scheme solved with Newton (above its Courant)
    jacobian_refreshes: int = 0  # linearised steps redone with a fresh Jacobian (check missed)
    history: list = field(default_factory=list)


# what a checkpoint carries on, so that a restarted run's summary counts from its start
_COUNTED = ("solves", "newton_iterations", "linear_iterations", "wall_s", "jacobian_retries",
            "step_halvings", "newton_steps", "jacobian_refreshes")


class _GradientRecovery:
    """G ≈ ∇u_h, continuous P1 tensor: lumped L2 projection G_i = ∫∇u_h φ_i / ∫φ_i.

    Refreshed at every residual evaluation (so the residual is consistent at the solution) and
    frozen in the Jacobian (a small, τ-weighted term)."""

    def __init__(self, msh, u):
        gdim = msh.geometry.dim
        T = dx.functionspace(msh, dx.element("Lagrange", msh, 1, shape=(gdim, gdim)))
        self.G = fem.Function(T, name="grad_u")
        phi = ufl.TestFunction(T)
        self._rhs = dx.form(ufl.inner(ufl.grad(u), phi) * ufl.dx)
        ones = ufl.as_matrix([[1.0] * gdim] * gdim)
        self._b = dx.create_vector(self._rhs)
        lumped = dx.form(ufl.inner(ones, phi) * ufl.dx)
        mass = dx.assemble_vector(dx.create_vector(lumped), lumped)
        self._inv_mass = mass.copy()
        self._inv_mass.reciprocal()
        self._g = dx.petsc_vec(self.G)

    def update(self) -> None:
        dx.assemble_vector(self._b, self._rhs)
        self._g.pointwiseMult(self._b, self._inv_mass)
        self._g.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)


class FluidSolver:
    """Incompressible VANS (model A or B) on ``msh``.

    Args:
        msh: DOLFINx mesh (affine or curved).
        facet_tags: facet MeshTags; ``facet_names`` maps tag names to their ids.
        params: physical and numerical parameters.
        boundaries: tag name -> boundary spec (every facet tag needs one).
        alpha: void fraction: None (α ≡ 1, plain Navier-Stokes: no void-fraction term is built),
            a Function (P1 or DG0; the caller updates it before each step), or a UFL expression.
        source: momentum source S (N/m³): None, a vector Function, a UFL vector expression, or
            a callable ``source(u)`` of the unknown velocity returning one (a source linear in
            u, such as a drag treated implicitly, enters the Newton Jacobian).
        eddy_viscosity: μ_t (Pa s) added to the viscosity, e.g. :attr:`turbulence.KEpsilon.mu_t`
            (a Function the caller updates between steps); None builds the laminar forms.
    """

    _instances = itertools.count()

    def __init__(self, msh, facet_tags, facet_names: dict[str, int], params: FluidParams,
                 boundaries: dict[str, BoundarySpec], alpha=None, source=None,
                 eddy_viscosity=None):
        t0 = time.perf_counter()
        self.msh = msh
        self.comm = msh.comm
        self.params = params
        gdim = msh.geometry.dim
        self.gdim = gdim
        ku = 1 if params.element == "P1-P1" else 2
        Ve = dx.element("Lagrange", msh, ku, shape=(gdim,))
        Qe = dx.element("Lagrange", msh, 1)
        self.W = dx.functionspace(msh, dx.mixed_element([Ve, Qe]))
        self.V, self.V_to_W = dx.collapse(self.W.sub(0))
        self.Q, self.Q_to_W = dx.collapse(self.W.sub(1))
        W = self.W
        self.w = fem.Function(W, name="w")
        self.w_n = fem.Function(W)
        self.w_nm1 = fem.Function(W)
        self.w_k = fem.Function(W)  # iterate at which the stabilisation parameters are frozen
        self.t = 0.0
        self._dt_prev = None
        self._steps = 0
        self._courant_cells = None  # (shortest edge, velocity dofs) of the owned cells
        self.stats = SolveStats()
        self.linearised = params.scheme.endswith("-linearised")
        self._ke_pending = (0.0, 0)  # flow time and steps since k-ε's last step
        self._fnorms = None  # the residual norms of a linearised solve, while it runs
        self._held_norms = []
        self._prebuilt = False  # a Jacobian built before the solve that asks for it

        rho = params.density
        mu = params.viscosity
        self.rho_c = fem.Constant(msh, dx.ScalarType(rho))
        self.mu_c = fem.Constant(msh, dx.ScalarType(mu))
        self.turbulence = None
        if params.turbulence != "none":
            if eddy_viscosity is not None:
                raise FluidError(f"turbulence = {params.turbulence!r} computes the eddy viscosity; "
                                 "do not pass eddy_viscosity as well")
            eddy_viscosity = fem.Function(dx.functionspace(msh, dx.element("DG", msh, 0)),
                                          name="mu_t")
        self.eddy_viscosity = eddy_viscosity
        mu_eff = self.mu_c if eddy_viscosity is None else self.mu_c + eddy_viscosity
        model = params.model
        stab = params.stabilisation.resolved(params.element)
        self.stab = stab
        transient = not params.steady

        self.alpha = alpha
        a = 1.0 if alpha is None else alpha
        self._alpha_form = a
        self._alpha_hist = None
        u, p = ufl.split(self.w)
        self._u_ufl, self._mu_eff = u, mu_eff  # for the PCD preconditioner's operators
        v, q = ufl.TestFunctions(W)
        if callable(source) and not isinstance(source, ufl.core.expr.Expr):
            source = source(u)
        u_n, _ = ufl.split(self.w_n)
        u_nm1, _ = ufl.split(self.w_nm1)
        u_k, _ = ufl.split(self.w_k)

        self.inv_dt = fem.Constant(msh, dx.ScalarType(0.0 if params.steady else 1.0 / params.dt))
        inv_t = params.stabilisation.inverse_time_scale()  # a Constant: any T, one compiled form
        self.inv_time_scale = (self.inv_dt if inv_t is None
                               else fem.Constant(msh, dx.ScalarType(inv_t)))
        self.bdf = [fem.Constant(msh, dx.ScalarType(c)) for c in (1.0, -1.0, 0.0)]
        dudt = dalpha_dt = None
        if transient:
            a0, a1, a2 = self.bdf
            dudt = (a0 * u + a1 * u_n + a2 * u_nm1) * self.inv_dt
            if params.alpha_dt and isinstance(alpha, fem.Function):
                a_n = alpha.copy()
                a_nm1 = alpha.copy()
                self._alpha_hist = (a_n, a_nm1)
                dalpha_dt = (a0 * alpha + a1 * a_n + a2 * a_nm1) * self.inv_dt
        g = None
        if params.gravity and any(params.gravity):
            if len(params.gravity) != gdim:
                raise FluidError(f"gravity = {list(params.gravity)}: needs {gdim} components")
            g = fem.Constant(msh, np.asarray(params.gravity, dtype=dx.ScalarType))
        self.source = source

        h = ufl.CellDiameter(msh) / ku
        nu = mu_eff / self.rho_c  # constants, not literals: one compiled form for any viscosity
        self._recovery = None
        grad_u = None
        if stab.viscous_recovery:
            self._recovery = _GradientRecovery(msh, u)
            grad_u = self._recovery.G

        def residual(u_adv):
            tau = vans.stress(u, mu_eff)
            F = (vans.convection(self.rho_c, a, u, u_adv, v) + vans.viscous(model, a, tau, v)
                 + vans.pressure(model, a, p, v)
                 + vans.continuity(a, dalpha_dt, u, q, ufl.FacetNormal(msh)))
            if dudt is not None:
                F += vans.inertia(self.rho_c, a, dudt, v)
            fb = vans.body_force(self.rho_c, a, source, g, v)
            if fb is not None:
                F += fb
            if stab.supg or stab.pspg or stab.lsic:
                tau_m = vans.tau_momentum(u_k, h, nu, self.inv_time_scale)
                dxs = vans.stabilisation_measure(2 * ku + dx.geometry_degree(msh) - 1)
            if stab.supg or stab.pspg:
                R_m = vans.momentum_residual(model, self.rho_c, mu_eff, a, u, u_adv, p, dudt,
                                             source, g, grad_u)
                if stab.supg:
                    F += vans.supg(tau_m, u_adv, v, R_m, dxs)
                if stab.pspg:
                    F += vans.pspg(tau_m, self.rho_c, q, R_m, dxs)
            if stab.lsic:
                R_c = vans.continuity_residual(a, dalpha_dt, u)
                F += vans.lsic(vans.tau_continuity(tau_m, h, gdim), self.rho_c, v, R_c, dxs)
            return F

        self.bc = BoundaryConditions(W, self.V, self.V_to_W, facet_tags, facet_names, boundaries,
                                     model, self.rho_c, mu_eff, a, u, p, v,
                                     nu_molecular=self.mu_c / self.rho_c)
        F = residual(u)
        if self.bc.natural is not None:
            F += self.bc.natural
        self._F_ufl = F
        picard = params.solver.nonlinear == "picard"
        F_lin = F
        if picard:  # same residual, Jacobian of the Oseen problem (convecting velocity frozen)
            F_lin = residual(u_k)
            if self.bc.natural is not None:
                F_lin += self.bc.natural
        J = ufl.derivative(F_lin, self.w, ufl.TrialFunction(W))
        self.bcs = list(self.bc.bcs)
        if not self.bc.outlets:
            self.bcs.append(self._pressure_pin())
        self.F_form = dx.form(F)
        self.J_form = dx.form(J)
        self._force_phi = fem.Function(W)
        self._force_form = None
        self._force_tag = None
        self._flux_forms: dict = {}
        self._volume_form = None
        self._jacobian_key = None  # (dt, BDF weights) the kept Jacobian was built with
        self._jacobian_age = 0  # the requests since it was built (0: none built yet)
        self._full_newton = False  # every request builds (a step with a new dt, a retry)
        self._pcd = None  # the Schur split's PCD (Taylor-Hood, iterative), attached at the 1st J
        self._pcd_attached = False
        if params.turbulence != "none":
            self.turbulence = self._turbulence_model(u, a)
        self._setup_snes()
        self.setup_s = time.perf_counter() - t0

    # --- set-up helpers -----------------------------------------------------------------------
    def _turbulence_model(self, u, alpha):
        """The k-ε model on this solver's velocity, with inlet values from each inlet's
        intensity and length scale and the wall functions of the ``wall-function`` walls."""
        from .turbulence import KEpsilon, constants, inlet_values

        msh, p = self.msh, self.params
        c = constants(p.turbulence)
        dirichlet = []
        for _name, spec, facets in self.bc.inlet_facets:
            ell = spec.turbulence_length
            if ell == 0.0:
                area = self.bc.geometry.area(facets)
                d_h = area if self.gdim == 2 else np.sqrt(4 * area / np.pi)
                ell = 0.07 * d_h
            k_in, e_in = inlet_values(abs(spec.velocity), spec.turbulence_intensity, ell, c.c_mu)
            dirichlet.append((facets, k_in, e_in))
        k0, e0 = (dirichlet[0][1], dirichlet[0][2]) if dirichlet else (1e-6, 1e-6)
        walls = [(facets, spec) for _, spec, facets in self.bc.wall_functions]
        return KEpsilon(msh, u, p.turbulence, p.density, p.viscosity, alpha=alpha,
                        dirichlet=dirichlet, walls=walls, u_tau=self.bc.u_tau, k0=k0, eps0=e0,
                        consts=c, mu_t=self.eddy_viscosity,
                        inv_time_scale=p.stabilisation.inverse_time_scale())

    def _pressure_pin(self):
        """Fix the pressure at one dof when no boundary sets its level (pure velocity BCs).

        The dof is the one with the smallest coordinates (lexicographic), found identically on
        every partition; ghosts of it are included so lifting stays consistent."""
        X = self.Q.tabulate_dof_coordinates()
        n_own = self.Q.dofmap.index_map.size_local
        key = X[:n_own, 0] + 1e-3 * X[:n_own, 1] + 1e-6 * X[:n_own, 2]
        local = (float(key.min()), tuple(X[int(np.argmin(key))])) if n_own else (np.inf, ())
        best = min(self.comm.allgather(local), key=lambda kv: kv[0])
        x0 = np.array(best[1])
        self.pressure_pin_point = x0

        def marker(x):
            return np.linalg.norm(x.T - x0, axis=1) < 1e-12 * (1.0 + np.linalg.norm(x0))

        dofs = fem.locate_dofs_geometrical((self.W.sub(1), self.Q), marker)
        zero = fem.Function(self.Q)
        return fem.dirichletbc(zero, dofs, self.W.sub(1))

    def _option_error(self, e) -> FluidError:
        """What to raise when PETSc refuses the options: the scene's option it refuses (a
        ``*_type`` it does not know), else the error code with every option of this solver."""
        mine = self.params.solver.petsc_options
        for k, v in mine.items():
            kind = next((c for c in (PETSc.KSP, PETSc.PC, PETSc.SNES)
                         if k.endswith(f"{c.__name__.lower()}_type")), None)
            if kind is None or not isinstance(v, str):
                continue
            obj = kind().create(PETSc.COMM_SELF)
            try:
                obj.setType(v)
            except PETSc.Error:
                return FluidOptionError(
                    f"fluid.solver.petsc_options.{k} = {v!r}: PETSc has no such "
                    f"{kind.__name__} type (PETSc error {e.ierr}; see the PETSc manual's "
                    f"{kind.__name__}Type list)")
            finally:
                obj.destroy()
        opts = ", ".join(f"{k} = {v}" for k, v in self._opts.items())
        return FluidOptionError(f"fluid.solver.petsc_options: PETSc refused this solver's options "
                                f"(PETSc error {e.ierr}): {opts}")

    def _petsc_options(self) -> dict:
        so = self.params.solver
        n = self.W.dofmap.index_map.size_global * self.W.dofmap.index_map_bs
        preset = so.preset
        if preset == "auto":  # 3D factorisations fill far more: a quarter of the 2D limit
            limit = so.direct_max_dofs if self.gdim == 2 else so.direct_max_dofs // 4
            preset = "direct" if n <= limit else "iterative"
        self.preset = preset
        self.schur = None  # the iterative preset's Schur approximation (below)
        if self.bc.no_penetration is not None and preset != "direct":
            self.bc.no_penetration.kappa = KAPPA_ITERATIVE
        # (a jacobian_lag is kept by _assemble_J, not by PETSc's lag options: its count and the
        # lagged matrix then go into a checkpoint, and a restart continues bitwise)
        opts = {"snes_type": "newtonls", "snes_linesearch_type": "basic"}
        if preset == "direct":
            opts.update(ksp_type="preonly", pc_type="lu", pc_factor_mat_solver_type="mumps")
            if not petsc_has("lu", "mumps"):
                opts["pc_factor_mat_solver_type"] = "superlu_dist"
        elif preset == "asm":
            opts.update(ksp_type="gmres", ksp_gmres_restart=200, ksp_rtol=1e-8, pc_type="asm",
                        pc_asm_overlap=1, sub_pc_type="ilu", sub_pc_factor_levels=1)
        else:  # iterative: block upper-triangular Schur preconditioner, one AMG cycle per block
            opts.update(ksp_type="fgmres", ksp_gmres_restart=200, ksp_rtol=1e-6,
                        ksp_max_it=1000, pc_type="fieldsplit", pc_fieldsplit_type="schur",
                        pc_fieldsplit_schur_fact_type="upper",
                        fieldsplit_u_ksp_type="preonly", fieldsplit_u_pc_type="gamg",
                        fieldsplit_p_ksp_type="preonly")
            # The velocity block is a convection-diffusion operator at cell Péclet numbers of
            # 10 and more, on which AMG with Gauss-Seidel smoothing stagnated (hypre and GAMG:
            # 500 GMRES iterations at 1e-6 on DFG 3D-1Z's Taylor-Hood block; 300 per Newton
            # step on the device's P1-P1 spin-up) and smoothed aggregation with ILU smoothing
            # converged (7; 6): that, which both PETSc builds have.
            ilu_smoothing = dict(fieldsplit_u_mg_levels_ksp_type="richardson",
                                 fieldsplit_u_mg_levels_ksp_max_it=2,
                                 fieldsplit_u_mg_levels_pc_type="bjacobi",
                                 fieldsplit_u_mg_levels_sub_pc_type="ilu")
            schur = so.schur
            if schur == "auto":
                schur = "selfp" if self.params.element == "P1-P1" else "pcd"
            self.schur = schur
            if schur in ("selfp", "pcd+selfp"):
                # PETSc's selfp Schur matrix, PSPG's block minus B diag(F)^-1 B^T; hypre's
                # hybrid Gauss-Seidel failed on it in the device's first small step (where
                # PSPG's τ/Δt = 10 weights its rows), l1-Jacobi smoothing did not
                opts.update(pc_fieldsplit_schur_precondition="selfp")
                if petsc_has("hypre"):
                    amg = dict(pc_type="hypre", pc_hypre_boomeramg_relax_type_all="l1scaled-Jacobi")
                    if self.gdim == 3:  # hypre's manual: 0.25 (its default) for 2D Laplacians,
                        # 0.5-0.6 for 3D, 0.9 for elasticity; on the selfp matrix's wide stencil
                        # 0.9 took the device's count per Newton step from growing 3x per level
                        # to about flat (docs/fluid.md)
                        amg["pc_hypre_boomeramg_strong_threshold"] = 0.9
                    opts.update(ilu_smoothing)
                else:  # GAMG on the selfp matrix stalled behind the ILU-smoothed velocity
                    # cycle on 2 ranks (DFG 3D-1Z, PETSc 3.24): GAMG's own smoothing on both
                    amg = dict(pc_type="gamg")
                # pcd+selfp: the sum's AMG cycle on the selfp matrix (pcd.SchurSum) reads these
                where = "fieldsplit_p_" if schur == "selfp" else "fieldsplit_p_sum_"
                opts.update({where + k: v for k, v in amg.items()})
                if schur == "pcd+selfp":
                    opts.update(fieldsplit_p_pc_type="none")
            else:
                # Taylor-Hood has no pressure block: selfp's B diag(F)^-1 B^T misses the
                # convection, the Schur split takes PCD (pcd.py) instead
                opts.update(ilu_smoothing, pc_fieldsplit_schur_precondition="a11",
                            fieldsplit_p_pc_type="none")
        mine = so.petsc_options
        self._use_pcd = (opts.get("fieldsplit_p_pc_type") == "none" and "fieldsplit_p_pc_type"
                         not in mine and "pc_fieldsplit_schur_precondition" not in mine)
        opts.update(mine)
        return opts

    def _setup_snes(self):
        self.A = dx.create_matrix(self.J_form)
        self.b = dx.create_vector(self.F_form)
        self.x = dx.petsc_vec(self.w)
        # The options stay in the database while this solver lives: field-split sub-solvers read
        # theirs only at the first solve.  A unique prefix per solver keeps them apart.
        n = next(FluidSolver._instances)
        prefix = "vansdem_fluid_" if n == 0 else f"vansdem_fluid{n}_"
        self.options_prefix = prefix
        opts = PETSc.Options()
        self._opts = self._petsc_options()
        for k, v in self._opts.items():
            opts[prefix + k] = "" if v is None else (str(v).lower() if isinstance(v, bool) else v)
        self.snes = self._new_snes()
        self.snes_linearised = self._linearised_snes() if self.linearised else None

    def _new_snes(self):
        so = self.params.solver
        snes = PETSc.SNES().create(self.comm)
        snes.setOptionsPrefix(self.options_prefix)
        snes.setFunction(_weak(self._assemble_F), self.b)  # weak: see _weak
        snes.setJacobian(_weak(self._assemble_J), self.A)
        snes.setTolerances(rtol=so.rtol, atol=so.atol, max_it=so.max_it)
        ksp = snes.getKSP()
        ksp.setOperators(self.A)
        if self._opts.get("pc_type") == "fieldsplit":
            pc = ksp.getPC()
            pc.setType("fieldsplit")
            # the velocity split in blocks of gdim (a node's components, consecutive in W):
            # GAMG then aggregates nodes, not single components
            pc.setFieldSplitIS(("u", self._index_set(self.V_to_W, self.gdim)),
                               ("p", self._index_set(self.Q_to_W)))
        try:
            snes.setFromOptions()
            ksp.setFromOptions()
        except PETSc.Error as e:
            raise self._option_error(e) from None
        if self._use_pcd and self._opts.get("pc_type") == "fieldsplit":
            self._pcd = self._new_pcd()
        return snes

    def _new_pcd(self):
        from .pcd import PressureConvectionDiffusion, SchurSum

        fdim = self.gdim - 1
        self.msh.topology.create_connectivity(fdim, self.gdim)
        facets = [f for _, _, f in self.bc.inlet_facets]
        facets = np.unique(np.concatenate(facets)) if facets else np.zeros(0, np.int32)
        inlet = fem.locate_dofs_topological(self.Q, fdim, facets.astype(np.int32))
        inv_dt = None if self.params.steady else (self.bdf[0], self.inv_dt)
        pcd = PressureConvectionDiffusion(
            self.Q, self.Q_to_W, self.W.dofmap.index_map.size_local, self.rho_c, self._mu_eff,
            self._alpha_form, self._u_ufl, inv_dt, inlet, self.options_prefix + "fieldsplit_p_",
            variable_viscosity=self.eddy_viscosity is not None)
        if self.schur == "pcd+selfp":
            return SchurSum(pcd, self.options_prefix + "fieldsplit_p_sum_")
        return pcd

    def _attach_pcd(self) -> None:
        """The PCD context on the Schur split's PC: the split's sub-solvers exist only once the
        field split is set up, on the first Jacobian."""
        ksp = self.snes.getKSP()
        ksp.setUp()
        pc_p = ksp.getPC().getFieldSplitSubKSP()[1].getPC()
        pc_p.setType("python")
        pc_p.setPythonContext(self._pcd)
        self._pcd_attached = True

    def _linearised_snes(self):
        """The SNES of a linearised step: ``corrections`` Newton corrections without a
        convergence test, each followed by the residual (the step's check), on the Newton
        SNES's KSP, so that both use one kept factorisation."""
        so = self.params.solver
        snes = PETSc.SNES().create(self.comm)
        snes.setFunction(_weak(self._assemble_F), self.b)
        snes.setJacobian(_weak(self._assemble_J), self.A)
        snes.setKSP(self.snes.getKSP())
        # the line search by option: petsc4py 3.18 has no getLineSearch
        snes.setOptionsPrefix(self.options_prefix + "lin_")
        PETSc.Options()[self.options_prefix + "lin_snes_linesearch_type"] = "basic"
        self._opts["lin_snes_linesearch_type"] = "basic"  # deleted with the others
        snes.setType("newtonls")
        snes.setFromOptions()
        snes.setTolerances(max_it=so.corrections)
        snes.setConvergenceTest("skip")
        return snes

    def _linearised_solve(self, guess) -> int:
        """One linearised step from ``guess`` (in ``w``): its corrections, checked; missed on a
        kept Jacobian, redone from the guess with a fresh one; missed on a fresh one, Newton
        goes on from there.  Returns the Newton iterations."""
        its = self._solve_checked()
        if self._held():
            return its
        if self._jacobian_age != 1:  # the kept Jacobian is stale
            self.stats.jacobian_refreshes += 1
            self.w.x.array[:] = guess
            self._full_newton = True
            its += self._solve_checked()
            self._full_newton = False
            if self._held():
                return its
        self.stats.newton_steps += 1
        return its + self._solve()

    def _solve_checked(self) -> int:
        """The linearised SNES with the residual norms recorded.  A Jacobian due in it is built
        before its first residual: with the no-penetration penalty, whose scale each new
        Jacobian sets, a residual of the old scale and a Jacobian of the new one made a
        correction that left the wall rows' residual as it was."""
        lag = self.params.solver.jacobian_lag
        due = lag == 1 or self._full_newton or not 0 < self._jacobian_age < lag
        self._fnorms = []
        try:
            its = self._solve(self.snes_linearised,
                              prebuild=due and self.bc.no_penetration is not None)
        finally:
            self._held_norms, self._fnorms = self._fnorms, None
            self._prebuilt = False
        return its

    def _held(self) -> bool:
        """Whether the corrections brought the residual down by ``linearised_rtol`` (or below
        ``atol``)."""
        so, r = self.params.solver, self._held_norms
        return len(r) >= 2 and (r[-1] <= so.linearised_rtol * r[0] or r[-1] <= so.atol)

    def __del__(self):
        try:  # this solver's options, its preset's and its sub-solvers' (PCD's) defaults
            opts = PETSc.Options()
            for k in [k for k in opts.getAll() if k.startswith(self.options_prefix)]:
                del opts[k]
        except Exception:  # interpreter shutdown or a failed constructor
            pass

    def _index_set(self, sub_to_W, bs: int = 1):
        im = self.W.dofmap.index_map
        n_own = im.size_local * self.W.dofmap.index_map_bs
        own = np.sort(sub_to_W[sub_to_W < n_own] + im.local_range[0]).astype(np.int32)
        iset = PETSc.IS().createGeneral(own, comm=self.comm)
        if bs > 1:  # in blocks of bs consecutive indices on every rank, else GAMG aggregates dofs
            blocked = len(own) % bs == 0 and bool(
                np.all(own.reshape(-1, bs) - own[::bs, None] == np.arange(bs)))
            if self.comm.allreduce(blocked, op=dx.MPI.LAND):
                iset.setBlockSize(bs)
        return iset

    # --- SNES callbacks -------------------------------------------------------------------------
    def _sync(self, x):
        if x.handle != self.x.handle:
            x.copy(self.x)
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        self.w_k.x.array[:] = self.w.x.array
        if self._recovery is not None:
            self._recovery.update()

    def _assemble_F(self, snes, x, b):
        self._sync(x)
        # no lifting: _solve() sets the BC values into x, and the Jacobian's unit rows keep them
        # (F = x - g = 0 there), so -J (g - x) on the other rows is zero; the lifting was 40 %
        # of the fluid's time on the device mesh (a pass over the Jacobian form's coefficients)
        dx.assemble_vector(b, self.F_form, None, self.bcs, x0=self.x, alpha=-1.0)
        pen = self.bc.no_penetration
        if pen is not None:
            if pen.beta is None:  # its scale comes from the Jacobian, not assembled yet
                self._jacobian_age = 1
                self._build_J(x, self.A)
            pen.add_residual(b, self.w.x.array)
        if self._fnorms is not None:
            self._fnorms.append(b.norm())

    def _assemble_J(self, snes, x, A, P):
        """The Jacobian at x, or, with ``jacobian_lag`` > 1, the last one kept (modified
        Newton): rebuilt at every lag-th request, counted across solves, and at every request
        of a solve that asks for a full Newton.  A matrix left untouched keeps its PETSc state,
        so the preconditioner (the factorisation) is not set up again either."""
        lag = self.params.solver.jacobian_lag
        if self._prebuilt:
            self._prebuilt = False
            return
        if lag > 1 and not self._full_newton and 0 < self._jacobian_age < lag:
            self._jacobian_age += 1
            return
        self._jacobian_age = 1
        self._build_J(x, A)

    def _build_J(self, x, A):
        self._sync(x)
        dx.assemble_matrix(A, self.J_form, self.bcs)
        pen = self.bc.no_penetration
        if pen is not None:
            pen.set_beta(A)
            pen.add_jacobian(A)
        if self._pcd is not None:
            self._pcd.update()
            if not self._pcd_attached:
                self._attach_pcd()

    # --- solving ----------------------------------------------------------------------------------
    def _solve(self, snes=None, prebuild: bool = False):
        snes = snes or self.snes
        dx.set_bc(self.x, self.bcs)
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        if prebuild:  # the Jacobian now, at the start; the solve's first request takes it
            self._build_J(self.x, self.A)
            self._jacobian_age = 1
            self._prebuilt = True
        t0 = time.perf_counter()
        try:
            snes.solve(None, self.x)
        except PETSc.Error as e:  # a type set up only now (a factor package, a sub-solver)
            if e.ierr == PETSC_ERR_UNKNOWN_TYPE:
                raise self._option_error(e) from None
            raise FluidError(f"fluid solve at t = {self.t:.6g}: PETSc error {e.ierr} (preset "
                             f"'{self.preset}', options prefix {self.options_prefix})") from None
        dt = time.perf_counter() - t0
        reason = snes.getConvergedReason()
        its = snes.getIterationNumber()
        lin = snes.getLinearSolveIterations()
        st = self.stats
        st.solves += 1
        st.newton_iterations += its
        st.linear_iterations += lin
        st.wall_s += dt
        if reason <= 0:
            kreason = snes.getKSP().getConvergedReason()
            raise FluidError(
                f"fluid solve diverged at t = {self.t:.6g}: SNES "
                f"{_reason_name(PETSc.SNES.ConvergedReason, reason)} after {its} iterations "
                f"(|F| = {snes.getFunctionNorm():.3e}); last KSP "
                f"{_reason_name(PETSc.KSP.ConvergedReason, kreason)} "
                f"(preset '{self.preset}', options prefix {self.options_prefix})")
        self.x.ghostUpdate(addv=PETSc.InsertMode.INSERT, mode=PETSc.ScatterMode.FORWARD)
        if not np.all(np.isfinite(self.w.x.array)):
            raise FluidError(f"fluid solve at t = {self.t:.6g} produced NaN/Inf")
        return its

    def solve_steady(self) -> int:
        """Solve the steady problem; returns the Newton iteration count."""
        if not self.params.steady:
            raise FluidError("solve_steady() needs params.steady = True (use step() otherwise)")
        self.bc.update(self.t)
        return self._solve()

    def step(self, dt: float | None = None) -> int:
        """Advance one time step of ``dt`` (default ``params.dt``); returns Newton iterations.
        A step whose flow solve fails is redone as two half steps (``solver.max_halvings``)."""
        if self.params.steady:
            raise FluidError("step() needs a transient solver (params.steady = False)")
        dt = self.params.dt if dt is None else float(dt)
        if not dt > 0:
            raise FluidError(f"dt = {dt}: must be > 0")
        return self._step_or_halve(dt, self.params.solver.max_halvings)

    def _step_or_halve(self, dt: float, halvings: int) -> int:
        # a prescribed α_f (coupling) is held over both halves: its ∂α/∂t lands in the first
        try:
            return self._step(dt)
        except SolveDiverged:
            if halvings == 0:
                raise
            self.stats.step_halvings += 1
            return (self._step_or_halve(0.5 * dt, halvings - 1)
                    + self._step_or_halve(0.5 * dt, halvings - 1))

    def _step(self, dt: float) -> int:
        bdf2 = self.params.scheme.startswith("bdf2") and self._steps >= 1
        if bdf2:
            om = dt / self._dt_prev
            coeffs = ((1 + 2 * om) / (1 + om), -(1 + om), om**2 / (1 + om))
        else:
            coeffs = (1.0, -1.0, 0.0)
        for c, val in zip(self.bdf, coeffs):
            c.value = val
        self.inv_dt.value = 1.0 / dt
        # initial guess: linear extrapolation in time when the history has it
        if self._steps >= 1:
            om = dt / self._dt_prev
            self.w.x.array[:] = (1 + om) * self.w_n.x.array - om * self.w_nm1.x.array
        so = self.params.solver
        linearised = self.linearised and self.courant(dt) <= so.linearised_max_courant
        self.t += dt
        self.bc.update(self.t)
        # a lagged Jacobian is only good for the dt and BDF weights it was built with
        key = (dt, *coeffs)
        fresh = self.params.solver.jacobian_lag > 1 and key != self._jacobian_key
        self._full_newton = fresh
        self._jacobian_key = key
        guess = self.w.x.array.copy()
        if self.linearised and not linearised:
            self.stats.newton_steps += 1
        try:
            try:
                if linearised:
                    its = self._linearised_solve(guess)
                else:
                    its = self._solve()
            except FluidError:
                if linearised:  # its linear solve failed or left NaN: Newton, as above the limit
                    linearised = False
                    self.stats.newton_steps += 1
                elif self.params.solver.jacobian_lag == 1 or fresh:
                    raise
                else:  # modified Newton failed on its stale Jacobian: once more with fresh ones
                    self.stats.jacobian_retries += 1
                fresh = self._full_newton = True
                self.w.x.array[:] = guess
                its = self._solve()
        except FluidError as e:  # leave the last good state, so that a smaller dt can be tried
            self.t -= dt
            self.w.x.array[:] = self.w_n.x.array
            self.bc.update(self.t)
            raise SolveDiverged(str(e)) from e
        finally:
            self._full_newton = False
            self._fnorms = None
        self.w_nm1.x.array[:] = self.w_n.x.array
        self.w_n.x.array[:] = self.w.x.array
        if self.turbulence is not None:  # segregated: k and ε on the new velocity, then μ_t
            self._ke_pending = (self._ke_pending[0] + dt, self._ke_pending[1] + 1)
            if self._ke_pending[1] >= self.params.turbulence_interval:
                self.turbulence.step(self._ke_pending[0])
                self._ke_pending = (0.0, 0)
        if self._alpha_hist is not None:
            a_n, a_nm1 = self._alpha_hist
            a_nm1.x.array[:] = a_n.x.array
            a_n.x.array[:] = self.alpha.x.array
        self._dt_prev = dt
        self._steps += 1
        return its

    @property
    def last_dt(self) -> float | None:
        """The step (s) of the last time step taken (None before the first)."""
        return self._dt_prev

    def courant(self, dt: float | None = None) -> float:
        """The largest cell Courant number |u| dt / h over the mesh (collective): |u| the
        largest velocity at the cell's velocity dofs, h its shortest edge (straight cells);
        ``dt`` defaults to the last step's."""
        dt = self._dt_prev if dt is None else dt
        if self._courant_cells is None:
            V1 = dx.functionspace(self.msh, dx.element("Lagrange", self.msh, 1))
            n = self.msh.topology.index_map(self.msh.topology.dim).size_local
            X = V1.tabulate_dof_coordinates()[:, : self.gdim]
            C = X[dx.cell_dofs(V1)[:n]]
            k = C.shape[1]
            edges = [np.linalg.norm(C[:, a] - C[:, b], axis=1)
                     for a in range(k) for b in range(a + 1, k)]
            self._courant_cells = (np.min(edges, axis=0), dx.cell_dofs(self.V)[:n])
        h, dofs = self._courant_cells
        u = self.w.x.array[self.V_to_W].reshape(-1, self.gdim)
        speed = np.linalg.norm(u, axis=1)[dofs].max(axis=1, initial=0.0)
        local = float((speed * (dt or 0.0) / h).max(initial=0.0))
        return self.msh.comm.allreduce(local, op=dx.MPI.MAX)

    # --- state ------------------------------------------------------------------------------------
    def state(self) -> dict:
        """This rank's part of everything that evolves (restore on the same mesh, partition and
        rank count): the solution and its time history, time, step counters, α history, k-ε,
        the no-penetration penalty and a kept (lagged) Jacobian with its age."""
        d = {"w": self.w.x.array.copy(), "w_n": self.w_n.x.array.copy(),
             "w_nm1": self.w_nm1.x.array.copy(),
             "scalars": np.array([self.t, self._dt_prev or 0.0, self._steps]),
             "ke_pending": np.array(self._ke_pending),
             "stats": np.array([getattr(self.stats, k) for k in _COUNTED], dtype=float)}
        for i, h in enumerate(self._alpha_hist or ()):
            d[f"alpha_hist{i}"] = h.x.array.copy()
        pen = self.bc.no_penetration
        if pen is not None and pen.beta is not None:  # the next residual's, from the last Jacobian
            d["penalty_beta"] = pen.beta.copy()
        if self.params.solver.jacobian_lag > 1 and self._jacobian_age:  # the kept Jacobian
            for k, v in zip(("indptr", "indices", "values"), self.A.getValuesCSR()):
                d[f"jacobian_{k}"] = v.copy()
            d["jacobian_kept"] = np.array([self._jacobian_age, *(self._jacobian_key or ())])
        ke = self.turbulence
        if ke is not None:
            for name in ("k", "eps", "k_n", "eps_n", "mu_t"):
                d[f"ke_{name}"] = getattr(ke, name).x.array.copy()
            d["ke_ever"] = ke._ever.copy()
            if ke.u_tau is not None:  # the wall-function traction of the next flow solve
                d["ke_u_tau"] = ke.u_tau.x.array.copy()
        return d

    def restore(self, d: dict) -> None:
        if len(d["w"]) != len(self.w.x.array):
            raise FluidError(f"checkpoint: {len(d['w'])} local dofs, this solver has "
                             f"{len(self.w.x.array)} (another mesh, element or rank count)")
        for k in ("w", "w_n", "w_nm1"):
            getattr(self, k).x.array[:] = d[k]
        t, dt_prev, steps = d["scalars"].tolist()
        self.t, self._dt_prev, self._steps = t, (dt_prev or None), int(steps)
        if "ke_pending" in d:
            pending, n = d["ke_pending"].tolist()
            self._ke_pending = (pending, int(n))
        for k, v in zip(_COUNTED, d["stats"] if "stats" in d else ()):  # cumulative
            setattr(self.stats, k, type(getattr(self.stats, k))(v))
        for i, h in enumerate(self._alpha_hist or ()):
            h.x.array[:] = d[f"alpha_hist{i}"]
        if "penalty_beta" in d:
            self.bc.no_penetration.beta = d["penalty_beta"].copy()
        if "jacobian_values" in d:  # the same matrix, so the same factorisation next
            self.A.setValuesCSR(*(d[f"jacobian_{k}"] for k in ("indptr", "indices", "values")))
            self.A.assemble()
            age, *key = d["jacobian_kept"].tolist()
            self._jacobian_age, self._jacobian_key = int(age), (tuple(key) or None)
        ke = self.turbulence
        if ke is not None:
            for name in ("k", "eps", "k_n", "eps_n", "mu_t"):
                getattr(ke, name).x.array[:] = d[f"ke_{name}"]
            ke._ever[:] = d["ke_ever"]
            if ke.u_tau is not None:
                ke.u_tau.x.array[:] = d["ke_u_tau"]

    def reset_alpha_history(self) -> None:
        """Take the current α as its own past (∂α/∂t = 0 at the first step): call after setting
        the initial void fraction."""
        for h in self._alpha_hist or ():
            h.x.array[:] = self.alpha.x.array

    def set_initial(self, u=None, p=None) -> None:
        """Initial velocity/pressure: a callable f(x) -> (gdim, N) array, a UFL expression, or a
        Function on the same mesh.  Also becomes the time history (w_n = w_nm1 = w)."""
        for val, S, S_to_W in ((u, self.V, self.V_to_W), (p, self.Q, self.Q_to_W)):
            if val is None:
                continue
            f = fem.Function(S)
            if isinstance(val, ufl.core.expr.Expr) and not isinstance(val, fem.Function):
                f.interpolate(dx.expression(val, S))
            else:
                f.interpolate(val)
            self.w.x.array[S_to_W] = f.x.array
        self.w.x.scatter_forward()
        self.w_n.x.array[:] = self.w.x.array
        self.w_nm1.x.array[:] = self.w.x.array

    def velocity(self):
        """Velocity as a Function of the collapsed velocity space (a copy)."""
        u = fem.Function(self.V, name="velocity")
        u.x.array[:] = self.w.x.array[self.V_to_W]
        return u

    def pressure(self):
        p = fem.Function(self.Q, name="pressure")
        p.x.array[:] = self.w.x.array[self.Q_to_W]
        return p

    @property
    def num_dofs(self) -> int:
        return self.W.dofmap.index_map.size_global * self.W.dofmap.index_map_bs

    # --- post-processing --------------------------------------------------------------------------
    def flux(self, boundary: str, facet_tags, facet_names) -> float:
        """Outward volume flux of the fluid phase through a tagged boundary, ∫ α_f u·n dA (m³/s;
        m²/s in 2D)."""
        if boundary not in facet_names:
            raise FluidError(f"probes.fluxes: {boundary!r} is not a boundary tag; the mesh has "
                             f"{sorted(facet_names)}")
        tag = facet_names[boundary]
        if tag not in self._flux_forms:
            u, _ = ufl.split(self.w)
            ds = ufl.Measure("ds", domain=self.msh, subdomain_data=facet_tags)(tag)
            self._flux_forms[tag] = dx.form(self._alpha_form * ufl.dot(u, ufl.FacetNormal(self.msh))
                                            * ds)
        return self.comm.allreduce(fem.assemble_scalar(self._flux_forms[tag]), op=dx.MPI.SUM)

    def fluid_volume(self) -> float:
        """∫ α_f dx (m³; m² in 2D): with the boundary fluxes, the fluid phase's volume balance
        Σ ∫ α_f u·n dA + d/dt ∫ α_f dx = 0, which the continuity equation holds (tested with
        q = 1) to solver tolerance."""
        if self._volume_form is None:
            self._volume_form = dx.form(self._alpha_form * ufl.dx(domain=self.msh))
        return self.comm.allreduce(fem.assemble_scalar(self._volume_form), op=dx.MPI.SUM)

    def force(self, boundary: str, facet_tags, facet_names) -> np.ndarray:
        """Force of the fluid on the tagged boundary (N; N/m in 2D), as the reaction of the
        momentum residual: F_i = -R(u, p; φ_i) with φ_i = e_i on the boundary's velocity dofs and 0
        elsewhere.  This equals ∮ σ n_body dS for the exact solution and converges at the rate of
        the energy norm squared, much faster than integrating σn over the facets (Babuška & Miller
        1984, CMAME 45:57; John 2004 for DFG)."""
        if boundary not in facet_names:
            raise FluidError(f"forces.boundary = {boundary!r}: the mesh has tags "
                             f"{sorted(facet_names)}")
        tag = facet_names[boundary]
        if self._force_form is None or self._force_tag != tag:
            R = ufl.action(self._F_ufl, self._force_phi)
            # model A keeps α∇p unintegrated; add its boundary term so that R is the traction
            uphi, _ = ufl.split(self._force_phi)
            _, p = ufl.split(self.w)
            ds = ufl.Measure("ds", domain=self.msh, subdomain_data=facet_tags)(tag)
            extra = vans.outlet_pressure(self.params.model, self._alpha_form, p, uphi,
                                         ufl.FacetNormal(self.msh), ds)
            self._force_form = dx.form(R if extra is None else R + extra)
            self._force_tag = tag
        fdim = self.msh.topology.dim - 1
        facets = facet_tags.indices[facet_tags.values == tag]
        self.w_k.x.array[:] = self.w.x.array
        out = np.zeros(self.gdim)
        for i in range(self.gdim):
            Wi = self.W.sub(0).sub(i)
            dofs = fem.locate_dofs_topological(Wi, fdim, facets)
            self._force_phi.x.array[:] = 0.0
            self._force_phi.x.array[dofs] = 1.0
            val = fem.assemble_scalar(self._force_form)
            out[i] = -self.comm.allreduce(val, op=dx.MPI.SUM)
        return out
