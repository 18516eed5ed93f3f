"""Typed, validated parameters of the fluid solver (SI units).

Each dataclass checks itself in ``__post_init__`` and raises :class:`FluidError` naming the field,
the value and what is allowed; ``coupling.app.scene`` reads TOML into these classes and prefixes the
scene key path to the message.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .errors import require

ELEMENTS = ("P1-P1", "P2-P1")
MODELS = ("A", "B")
SCHEMES = ("bdf1", "bdf2", "bdf1-linearised", "bdf2-linearised")
NONLINEAR = ("newton", "picard")
PRESETS = ("auto", "direct", "iterative", "asm")
SCHURS = ("auto", "selfp", "pcd", "pcd+selfp")  # the iterative preset's Schur approximation
TIME_SCALES = ("step", "none")


@dataclass(frozen=True)
class Stabilisation:
    """Residual-based stabilisation switches; ``None`` means the element's default
    (all on for equal-order P1-P1, all off for inf-sup stable Taylor-Hood P2-P1).
    ``viscous_recovery``: put the viscous term back into the P1 residual from a recovered
    (lumped-L2-projected) velocity gradient.  Off by default: it raises the L2 velocity order of
    P1-P1 in viscous-dominated flow (Ethier-Steinman at ν = 1: 1.47 -> 1.88) but, being lagged in
    the Jacobian, costs Newton iterations (about 1.8x the solve time on DFG 2D-1).
    ``time_scale``: the time scale T in τ_M's (2/T)²: ``step`` (T = Δt, Bazilevs et al. 2007),
    ``none`` (the steady τ_M: advection and diffusion only) or a number of seconds (a fixed T).
    With ``step`` τ_M -> Δt/2 at small Courant numbers, so the stabilised solution depends on Δt
    (Hsu et al. 2010, CMAME 199:828); ``none`` leaves τ_M = h/(2|u|) unbounded where the flow
    is at rest (an impulsive start); a fixed T bounds τ_M by T/2 and is the same problem at every
    step (a scene that spins up at a coarse step sets T to it).  It applies to the k-ε
    equations' SUPG too."""

    supg: bool | None = None
    pspg: bool | None = None
    lsic: bool | None = None
    viscous_recovery: bool = False
    time_scale: str | float = "step"

    def __post_init__(self):
        t = self.time_scale
        number = isinstance(t, (int, float)) and not isinstance(t, bool)
        require((number and math.isfinite(t) and t > 0) or (not number and t in TIME_SCALES),
                "time_scale", t, f"one of {TIME_SCALES} or a time in seconds > 0")

    def inverse_time_scale(self) -> float | None:
        """The fixed 1/T of τ_M's (2/T)² (0 with ``none``), or None with ``step`` (1/Δt)."""
        if self.time_scale == "step":
            return None
        return 0.0 if self.time_scale == "none" else 1.0 / float(self.time_scale)

    def resolved(self, element: str) -> Stabilisation:
        on = element == "P1-P1"
        supg = on if self.supg is None else self.supg
        pspg = on if self.pspg is None else self.pspg
        return Stabilisation(
            supg=supg,
            pspg=pspg,
            lsic=on if self.lsic is None else self.lsic,
            viscous_recovery=self.viscous_recovery and (supg or pspg),
            time_scale=self.time_scale,
        )


@dataclass(frozen=True)
class SolverOptions:
    """Nonlinear and linear solver settings.

    ``preset``: ``direct`` (MUMPS LU), ``iterative`` (FGMRES + block upper-triangular Schur
    field split, one smoothed-aggregation cycle with ILU smoothing on the velocity block;
    P1-P1: PETSc's selfp Schur approximation with one hypre cycle of l1-Jacobi smoothing,
    strong threshold 0.9 in 3D (without hypre: GAMG on both blocks with its own smoothing);
    Taylor-Hood: the pressure convection-diffusion approximation of ``pcd.py`` on the Schur
    block (``schur`` below chooses; a scene's
    ``fieldsplit_p_pc_type`` or ``pc_fieldsplit_schur_precondition`` replaces), ``asm`` (GMRES +
    additive Schwarz with ILU sub-solves; for P1-P1 only, ILU breaks down on the zero pressure
    block of Taylor-Hood), ``auto`` (direct up to ``direct_max_dofs`` dofs in 2D and a quarter
    of that in 3D, iterative above).
    ``jacobian_lag`` > 1: rebuild the Jacobian and its factorisation only every that many Newton
    iterations, counted across time steps (modified Newton: more, much cheaper iterations).
    ``max_halvings``: a time step whose flow solve fails is redone as two steps of half the
    size, nested up to that many times (0: raise at once); counted in ``stats.step_halvings``.
    ``corrections``: the Newton corrections of each step of a ``*-linearised`` scheme (taken
    without a convergence test; 1 = one linear solve per step), after which the residual must
    have fallen by ``linearised_rtol`` (or below ``atol``): a step that misses it on a kept
    Jacobian is redone from its start with a fresh one, a Newton step (counted in
    ``stats.jacobian_refreshes``; the next steps keep that Jacobian).  A step whose extrapolated
    start has a cell Courant number |u| Δt / h above ``linearised_max_courant`` (a fluid
    spin-up's large steps) is solved with Newton to ``rtol`` (``stats.newton_steps``).  k-ε
    keeps its one linear solve per equation and step with fresh matrices (kept ones failed: the
    Patankar sink ρε/k changes by orders of magnitude from step to step where k is near its
    floor); ``turbulence_interval`` makes it cheaper.
    ``schur``: the ``iterative`` preset's Schur approximation: ``selfp`` (P1-P1 only), ``pcd``,
    ``pcd+selfp`` (P1-P1 only: the sum of PCD's inverse and one AMG cycle on the selfp matrix,
    whose Krylov count grows far less with the mesh than selfp's, at about twice its cost on
    the meshes measured: docs/fluid.md) or ``auto`` (P1-P1: selfp; Taylor-Hood: pcd).
    ``petsc_options`` are set last under the prefix ``vansdem_fluid_`` and override everything.
    """

    preset: str = "auto"
    nonlinear: str = "newton"
    rtol: float = 1e-9
    atol: float = 1e-11
    max_it: int = 25
    jacobian_lag: int = 1
    direct_max_dofs: int = 200_000
    max_halvings: int = 3
    corrections: int = 1
    linearised_max_courant: float = 1.0
    linearised_rtol: float = 0.1
    schur: str = "auto"
    petsc_options: dict = field(default_factory=dict)

    def __post_init__(self):
        require(self.preset in PRESETS, "preset", self.preset, f"one of {PRESETS}")
        require(self.nonlinear in NONLINEAR, "nonlinear", self.nonlinear, f"one of {NONLINEAR}")
        require(self.schur in SCHURS, "schur", self.schur, f"one of {SCHURS}")
        require(0 < self.rtol < 1, "rtol", self.rtol, "must be in (0, 1)")
        require(self.atol >= 0, "atol", self.atol, "must be >= 0")
        require(self.max_it >= 1, "max_it", self.max_it, "must be >= 1")
        require(self.jacobian_lag >= 1, "jacobian_lag", self.jacobian_lag,
                "must be >= 1 (1 = new Jacobian every Newton iteration)")
        require(self.direct_max_dofs >= 0, "direct_max_dofs", self.direct_max_dofs, "must be >= 0")
        require(isinstance(self.max_halvings, int) and 0 <= self.max_halvings <= 10,
                "max_halvings", self.max_halvings, "an integer in 0..10 (0: no retry)")
        require(isinstance(self.corrections, int) and 1 <= self.corrections <= 10, "corrections",
                self.corrections, "an integer in 1..10 (Newton corrections per linearised step)")
        require(0 < self.linearised_rtol < 1, "linearised_rtol", self.linearised_rtol,
                "must be in (0, 1)")
        require(math.isfinite(self.linearised_max_courant) and self.linearised_max_courant > 0,
                "linearised_max_courant", self.linearised_max_courant, "a number > 0")
        for k, v in self.petsc_options.items():
            require(isinstance(k, str) and not k.startswith("-"), "petsc_options key", k,
                    "a PETSc option name without the leading '-' (e.g. 'ksp_type')")
            require(isinstance(v, (str, int, float, bool)) or v is None, f"petsc_options.{k}", v,
                    "a string, number, boolean or empty value")


@dataclass(frozen=True)
class FluidParams:
    """Physical and numerical parameters of the VANS solver.

    ``model``: VANS model "A" or "B" (Zhou et al. 2010, J. Fluid Mech. 661); with no void fraction
    both reduce to incompressible Navier-Stokes.  ``alpha_dt``: include the ∂α_f/∂t term of the
    continuity equation (needs a transient run).  ``scheme``: ``bdf1``/``bdf2`` solve each step's
    nonlinear equations with Newton to ``solver.rtol``; ``bdf1-linearised``/``bdf2-linearised``
    (linearly implicit BDF) take ``solver.corrections`` Newton corrections from the state
    extrapolated from the last two steps and stop, one linear solve per step by default: with the
    extrapolation's O(Δt²) start the first correction leaves an O(Δt⁴) error per step if its
    Jacobian is fresh (the W-method view, Steihaug & Wolfbrandt 1979, Math. Comp. 33:521: with a
    Jacobian kept for ``jacobian_lag`` steps the step stays consistent, its error grows with the
    Jacobian's age).  ``turbulence``: "none", "k-epsilon" (Launder &
    Spalding 1974) or "realizable-k-epsilon" (Shih et al. 1995), stepped after each flow step
    (segregated); a steady turbulent flow is the end of a transient (pseudo-time) run.
    ``turbulence_interval`` = N > 1: k and ε take one step of the last N flow steps' summed
    length every N flow steps (their time scale k/ε, milliseconds in the device, is many flow
    steps of a coupled run; μ_t then lags the flow by up to N steps).
    """

    density: float = 1.0
    viscosity: float = 1e-3
    element: str = "P1-P1"
    model: str = "A"
    steady: bool = False
    dt: float = 0.01
    scheme: str = "bdf2"
    gravity: tuple = ()
    alpha_dt: bool = True
    turbulence: str = "none"
    turbulence_interval: int = 1
    stabilisation: Stabilisation = field(default_factory=Stabilisation)
    solver: SolverOptions = field(default_factory=SolverOptions)

    def __post_init__(self):
        require(math.isfinite(self.density) and self.density > 0, "density", self.density,
                "must be a finite number > 0 (kg/m^3)")
        require(math.isfinite(self.viscosity) and self.viscosity > 0, "viscosity", self.viscosity,
                "must be a finite number > 0 (dynamic viscosity, Pa s)")
        require(self.element in ELEMENTS, "element", self.element, f"one of {ELEMENTS}")
        require(self.model in MODELS, "model", self.model, f"one of {MODELS}")
        require(self.scheme in SCHEMES, "scheme", self.scheme, f"one of {SCHEMES}")
        require(self.element == "P1-P1" or self.solver.schur in ("auto", "pcd"), "solver.schur",
                self.solver.schur, "for Taylor-Hood 'auto' or 'pcd' (selfp needs the pressure "
                "block of a stabilised pair)")
        require(not (self.steady and self.scheme.endswith("-linearised")), "scheme", self.scheme,
                "is a time-stepping scheme: a steady solve iterates Newton to its tolerance "
                "(use bdf1 or bdf2, or steady = false)")
        require(math.isfinite(self.dt) and self.dt > 0, "dt", self.dt,
                "must be a finite number > 0 (s)")
        turb = ("none", "k-epsilon", "realizable-k-epsilon")
        require(self.turbulence in turb, "turbulence", self.turbulence, f"one of {turb}")
        require(isinstance(self.turbulence_interval, int) and self.turbulence_interval >= 1,
                "turbulence_interval", self.turbulence_interval,
                "an integer >= 1 (flow steps per k-ε step)")
        require(self.turbulence == "none" or not self.steady, "turbulence", self.turbulence,
                "needs a transient run (steady = false; run to a steady state in pseudo-time)")
        require(all(isinstance(g, (int, float)) and math.isfinite(g) for g in self.gravity),
                "gravity", self.gravity, "a list of finite numbers, one per dimension (m/s^2)")

    @property
    def nu(self) -> float:
        return self.viscosity / self.density
