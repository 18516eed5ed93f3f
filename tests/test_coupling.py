"""The coupled loop (coupling.manager with locate, fields, void fraction, ownership): a settling
sphere (one- and two-way), a fixed bed against Ergun, the momentum balance of the source term,
hard cases and the parallel run.  The laws alone: test_coupling_forces.py; the settings:
test_coupling_config.py."""

import csv
import math
import os

import numpy as np
import pytest
import ufl
from scipy.optimize import brentq

from coupling.config import CouplingConfig
from coupling.errors import CouplingError
from coupling.locate import Locator
from coupling.manager import CouplingManager
from coupling.ownership import Ownership
from coupling.voidfraction import VoidFraction
from dem import DEMSolver, Interaction, Material, MaterialTable, ParticleSet
from fem_fluid import dolfinx_api as dx
from fem_fluid.boundary import NoSlip, Outlet, Slip, VelocityInlet
from fem_fluid.params import FluidParams
from fem_fluid.probe import PointProbe
from meshes import generators

G = (0.0, 0.0, -9.81)
RHO_P = 2500.0


def _materials(E=1e6):
    return MaterialTable([Material("glass", density=RHO_P, poisson=0.25, youngs=E)],
                         {("glass", "glass"): Interaction(0.8)})


# --- the laws -------------------------------------------------------------------------------------
@pytest.mark.mpi
def test_a_section_probe_gives_the_mean_over_the_cross_section(comm):
    """The mean of a linear pressure over a plane of the box (midpoint rule: exact), on every
    rank (1 and 2); a plane beside the mesh is named."""
    from fem_fluid.probe import SectionProbe

    tm = _box(comm)
    V = dx.functionspace(tm.mesh, dx.element("Lagrange", tm.mesh, 1))
    p = dx.dolfinx.fem.Function(V)
    p.interpolate(lambda x: 3.0 + 2.0 * x[0] - 5.0 * x[1] + 7.0 * x[2])
    lo, hi = np.zeros(3), np.array([0.02, 0.02, 0.04])  # the box of _box
    mid = (lo + hi) / 2
    z = lo[2] + 0.3 * (hi[2] - lo[2])
    assert SectionProbe(tm.mesh, "z", z)(p) == pytest.approx(3 + 2 * mid[0] - 5 * mid[1] + 7 * z,
                                                             rel=1e-12)
    with pytest.raises(ValueError, match="outside the mesh"):
        SectionProbe(tm.mesh, "x", hi[0] + 1.0)


def test_a_random_walk_needs_a_turbulence_model(comm):
    tm = _box(comm)
    dem = DEMSolver(ParticleSet(), _materials(), gravity=G, pair_contacts=False)
    with pytest.raises(CouplingError, match="dispersion = 'random-walk'.*fluid.turbulence"):
        CouplingManager(tm.mesh, tm.facet_tags, tm.facet_names, FluidParams(dt=1e-3),
                        {k: NoSlip() for k in tm.facet_names}, dem,
                        CouplingConfig(dispersion="random-walk"))


# --- the void fraction ----------------------------------------------------------------------------
def _alpha_steps(comm, deposit, steps):
    """A 1 mm sphere moved in ``steps`` equal steps along the box's diagonal (through ~15 cells
    of 3.3 mm and, on 2 ranks, across the partition), α_f smoothed over 2 mm: the largest
    change of α_f at a node in one step, and the largest error of ∫(1 - α_f) dx against V_p."""
    tm = _box(comm)
    loc = Locator(tm.mesh)
    vf = VoidFraction(tm.mesh, loc, "smoothed", smoothing_length=2e-3, deposit=deposit)
    r = np.array([5e-4])
    vp = 4 / 3 * math.pi * r[0] ** 3
    form = dx.form((1 - vf.alpha) * ufl.dx)
    path = np.linspace([0.003, 0.004, 0.006], [0.017, 0.016, 0.034], steps + 1)
    cells = np.full(1, -1)
    jump = err = 0.0
    old = None
    for x in path:
        cells = loc.claim(loc.update(x[None], cells))
        vf.distribute(x[None], r, cells)
        vf.update_alpha(r)
        a = vf.alpha.x.array.copy()
        if old is not None:
            jump = max(jump, comm.allreduce(np.abs(a - old).max(initial=0.0), op=dx.MPI.MAX))
        old = a
        err = max(err, abs(comm.allreduce(dx.dolfinx.fem.assemble_scalar(form)) / vp - 1))
    return jump, err


@pytest.mark.mpi
def test_linear_deposit_moves_the_void_fraction_continuously(comm):
    """With the ``linear`` load α_f changes in one step by O(step / cell): a quarter of the
    step gives a quarter of the largest nodal change once the step resolves the steepest
    stretch of the piecewise-linear map from position to α_f, more before (measured 0.29 on
    Debian 12's mesh, 0.31 on Debian 13's: gmsh 4.8 and 4.13 mesh the box differently); with
    the ``cell`` load a centre crossing a face moves α_f by a finite amount however small the
    step (ratio 1.00), which enters ∂α_f/∂t as a pulse of 1/Δt.  Both keep the particle's
    volume to the CG tolerance, on 1 and on 2 ranks (ghost nodes added to their owners)."""
    for deposit, lo, hi in (("linear", 0.2, 0.35), ("cell", 0.85, 1.15)):
        j1, e1 = _alpha_steps(comm, deposit, 60)
        j2, e2 = _alpha_steps(comm, deposit, 240)
        assert lo < j2 / j1 < hi, (deposit, j1, j2)
        assert max(e1, e2) < 1e-8


# --- a settling sphere ----------------------------------------------------------------------------
def _box(comm):
    return generators.load("closed-box", comm, lx=0.02, ly=0.02, lz=0.04, level=0)


def _start_above_a_rank_boundary(tm, comm):
    """A point 0.1 mm above the first place where a vertical line changes owner rank (of this
    mesh: the partitioner need not cut a second load of it the same way)."""
    loc = Locator(tm.mesh)
    z = np.linspace(0.035, 0.005, 301)
    for x, y in ((0.0101, 0.0099), (0.005, 0.005), (0.015, 0.015), (0.005, 0.015)):
        P = np.column_stack([np.full_like(z, x), np.full_like(z, y), z])
        own = np.where(loc.search(P) >= 0, comm.rank, comm.size)
        owner = np.empty_like(own)
        comm.Allreduce(own, owner, op=dx.MPI.MIN)
        k = np.flatnonzero(np.diff(owner))
        if len(k):
            return (x, y, z[k[0] + 1] + 1e-4)
    return (0.0101, 0.0099, 0.032)


@pytest.mark.mpi
def test_p1_fields_at_the_centres_from_barycentric_coordinates_equal_function_eval(comm):
    """u (P1-P1), the smoothed α_f and K_s and the k-ε model's k and ε gathered at points from their
    barycentric coordinates (the manager's path) equal ``Function.eval`` there to round-off,
    for random nodal values, on every rank (1 and 2)."""
    tm = _box(comm)
    dem = DEMSolver(ParticleSet(), _materials(), gravity=G, pair_contacts=False)
    cm = CouplingManager(tm.mesh, tm.facet_tags, tm.facet_names,
                         FluidParams(dt=1e-3, turbulence="k-epsilon"),
                         {k: NoSlip() for k in tm.facet_names}, dem,
                         CouplingConfig(void_fraction="smoothed", smoothing_length=2e-3,
                                        dispersion="random-walk"))
    rng = np.random.default_rng(5 + comm.rank)
    s = cm.fluid
    s.w.x.array[:] = rng.normal(size=s.w.x.array.shape)
    for f in (cm.vf.alpha, cm.vf.K_s, s.turbulence.k, s.turbulence.eps):
        f.x.array[:] = rng.uniform(0.5, 1.5, f.x.array.shape)
    cm.fields.update()
    x = np.random.default_rng(6).uniform([0, 0, 0], [0.02, 0.02, 0.04], (400, 3))  # all ranks'
    cells = cm.loc.search(x)
    x, cells = x[cells >= 0], cells[cells >= 0]
    assert comm.allreduce(len(x)) == 400
    lam = cm.loc.barycentric(x, cells)
    assert cm.fields.linear_velocity
    u_gather = cm.fields.at(x, cells, lam=lam)[0]
    u_eval = cm.fields.at(x, cells)[0]
    assert np.allclose(u_gather, u_eval, rtol=0, atol=1e-12)
    c32 = cells.astype(np.int32)
    a_eval = np.asarray(cm.vf.alpha.eval(x, c32)).ravel()
    assert np.allclose(cm.vf.p1_at(cm.vf.alpha, lam, cells), a_eval, rtol=0, atol=1e-12)
    k_eval = np.asarray(cm.vf.K_s.eval(x, c32)).ravel()  # the implicit threshold's K_s
    assert np.allclose(cm.vf.p1_at(cm.vf.K_s, lam, cells), k_eval, rtol=0, atol=1e-12)
    assert np.allclose(cm.fields.k_eps(x, cells, lam), cm.fields.k_eps(x, cells), rtol=0,
                       atol=1e-12)
    assert np.ptp(u_eval) > 0.5 and np.ptp(a_eval) > 0.1  # the fields vary over the points


@pytest.mark.mpi
def test_particles_that_stay_in_their_cell_are_searched_nowhere(comm):
    """Each rank locates the points it holds (the particles in its cells): after the first
    location a point still in its cell, or in a cell sharing a vertex with it, goes through no
    tree; points that moved further are searched, and agree with a fresh search; a point with
    no cell on this rank is searched only where an owned cell touches its voxel."""
    tm = _box(comm)
    loc = Locator(tm.mesh)
    rng = np.random.default_rng(3)
    x = rng.uniform([0.001] * 3, [0.019, 0.019, 0.039], (2000, 3))
    cells = loc.claim(loc.update(x, np.full(len(x), -1)))
    mine = cells >= 0
    x, cells = x[mine], cells[mine]  # this rank's particles
    assert comm.allreduce(len(x)) == 2000
    first = loc.searches
    cells = loc.update(x, cells)
    assert loc.searches == first  # nobody moved: no search at all

    def left(x, cells):  # points that left their cell
        return int(np.count_nonzero(~loc.inside(x, cells)))

    # a short move (cells are about 3.3 mm): found next door, or searched
    x[:50] += 1e-3 * rng.uniform(-1, 1, (50, 3))
    x = np.clip(x, 1e-4, [0.0199, 0.0199, 0.0399])
    n_left, hits0 = left(x, cells), loc.neighbour_hits
    cells = loc.update(x, cells)
    hits, searched = loc.neighbour_hits - hits0, loc.searches - first
    assert comm.allreduce(n_left) > 10
    assert hits + searched == n_left and hits >= 0.8 * n_left
    # a move further than any cell's neighbours reach (12 mm, three cells): searched
    far = np.flatnonzero((x[:, 0] < 0.0065) & (cells >= 0))[:10]
    x[far, 0] += 0.012
    hits0, first = loc.neighbour_hits, loc.searches
    # left this rank's cells above: searched again, unless no owned cell touches its voxel
    gone = int(np.count_nonzero((cells < 0) & (loc.hint(x) >= 0)))
    cells = loc.update(x, cells)
    assert loc.searches - first == len(far) + gone
    assert loc.neighbour_hits == hits0
    assert np.array_equal(loc.search(x), cells)  # a point that left this rank's cells: -1


@pytest.mark.mpi
def test_sample_point_void_fraction_is_the_point_by_point_count(comm):
    """The sample-point α_p, with its shortcut for spheres wholly inside their centre's cell,
    equals a plain count: each lattice point tree-searched, a particle's volume split over the
    cells by the share of its points found there.  Spheres of 0.2-2.4 mm in cells of about
    3.3 mm, so that many straddle faces (and, on 2 ranks, the rank boundary) and some stick
    out of the box; to round-off, on 1 and 2 ranks (where each rank holds the particles in its
    cells and ghost copies of the others')."""
    tm = _box(comm)
    loc = Locator(tm.mesh)
    vf = VoidFraction(tm.mesh, loc, method="sample-points", points_per_axis=4)
    rng = np.random.default_rng(7)
    x = rng.uniform([0.0005] * 3, [0.0195, 0.0195, 0.0395], (400, 3))
    r = rng.uniform(1e-4, 1.2e-3, len(x))
    ps = ParticleSet()
    ps.add(x, r, RHO_P)
    dem = DEMSolver(ps, _materials(), pair_contacts=False)
    cells = loc.update(x, np.full(len(x), -1))
    halo = None
    if comm.size > 1:  # the particles go to the ranks whose cells hold their centres
        own = Ownership(comm, loc, dem)
        cells, _ = own.locate(np.full(len(x), -1))
        halo = own.halo
        ps = dem.particles
        assert comm.allreduce(ps.n) == len(x) and comm.allreduce(halo.n_ghost) > 0
    k = ps.n + (halo.n_ghost if halo else 0)
    vf.distribute(ps.x[:k], ps.radius[:k],
                  np.concatenate([cells, np.full(k - ps.n, -1)]), halo)
    vf.update_alpha(ps.radius[:k])
    got = vf.alpha_p.x.array[vf._dof] * vf.volume

    m = len(vf.offsets)
    pc = loc.claim(loc.search((x[:, None, :] + r[:, None, None] * vf.offsets[None]).reshape(-1, 3)))
    row = np.repeat(np.arange(len(x)), m)
    count = np.zeros(len(x))
    comm.Allreduce(np.bincount(row[pc >= 0], minlength=len(x)).astype(float), count,
                   op=dx.MPI.SUM)
    assert np.all(count > 0)
    hit = pc >= 0
    vp = 4 / 3 * np.pi * r**3
    want = np.bincount(pc[hit], weights=(vp / count)[row[hit]], minlength=loc.n_owned)
    whole = comm.allreduce(np.count_nonzero(loc.clearance(ps.x[:ps.n], cells)
                                            >= ps.radius[:ps.n]))
    assert 20 < whole < len(x) - 20  # both the shortcut and the lattice are taken
    assert np.allclose(got, want, rtol=1e-12, atol=1e-12 * vp.max())
    total = comm.allreduce(got.sum())
    assert total == pytest.approx(vp.sum(), rel=1e-12)


def _settling(comm, mode, d, mu, dt, steps, forces=("drag:schiller-naumann", "pressure-gradient"),
              start=(0.0101, 0.0099, 0.032), tm=None, rho_p=RHO_P, coarse_graining=1.0, **config):
    """One sphere released at rest in a closed box of liquid (2 x 2 x 4 cm, 2k tetrahedra)."""
    tm = tm or _box(comm)
    params = FluidParams(density=1000.0, viscosity=mu, dt=dt, scheme="bdf1", gravity=G,
                         steady=mode == "one-way")
    ps = ParticleSet()
    ps.add([start], radius=d / 2, density=rho_p)
    dem = DEMSolver(ps, _materials(), gravity=G, pair_contacts=mode == "four-way")
    cm = CouplingManager(tm.mesh, tm.facet_tags, tm.facet_names, params,
                         {k: NoSlip() for k in tm.facet_names}, dem,
                         CouplingConfig(mode=mode, forces=forces, coarse_graining=coarse_graining,
                                        **config))
    def owner():  # under MPI only the rank whose cell holds the sphere has it
        mine = dem.particles.n > 0 and cm._cell_by_gid[0] >= 0
        return comm.allreduce(comm.rank if mine else comm.size, op=dx.MPI.MIN)

    def settling_speed():
        p = dem.particles
        return comm.allreduce(-p.v[0, 2] if p.n else 0.0, op=dx.MPI.SUM)

    cm.initialise()
    t, v, owners = [], [], [owner()]  # the start too: the first step may already cross
    for _ in range(steps):
        cm.step(dt)
        t.append(dem.t)
        v.append(settling_speed())
        owners.append(owner())
    return np.array(t), np.array(v), cm, owners


def test_the_spin_up_settles_at_the_coupled_step(comm):
    """``spinup_settle``: the spin-up's last part is taken at fluid.dt, so the particles enter a
    flow already stepped as the coupled run steps it (time and step count exact)."""
    tm = _box(comm)
    ps = ParticleSet()
    ps.add([(0.01, 0.01, 0.02)], radius=5e-5, density=RHO_P)
    dem = DEMSolver(ps, _materials(), gravity=G, pair_contacts=False)
    params = FluidParams(density=1000.0, viscosity=1e-3, dt=1e-3, scheme="bdf1", gravity=G)
    cm = CouplingManager(tm.mesh, tm.facet_tags, tm.facet_names, params,
                         {k: NoSlip() for k in tm.facet_names}, dem,
                         CouplingConfig(spinup_time=0.01, spinup_dt=2e-3, spinup_settle=4e-3))
    assert cm.spin_up() == 3 + 4
    assert cm.fluid.t == pytest.approx(0.01, abs=1e-15) and dem.t == cm.fluid.t
    assert cm.fluid.last_dt == 1e-3
    whole = CouplingManager(tm.mesh, tm.facet_tags, tm.facet_names, params,
                            {k: NoSlip() for k in tm.facet_names},
                            DEMSolver(ParticleSet(), _materials(), gravity=G, pair_contacts=False),
                            CouplingConfig(spinup_time=0.003, spinup_dt=2e-3,
                                           spinup_settle=0.003))
    assert whole.spin_up() == 3  # all of it at the coupled step, no stray long one
    with pytest.raises(CouplingError, match="spinup_settle"):
        CouplingConfig(spinup_time=0.01, spinup_settle=0.02)


def _terminal_sn(d, mu, rho=1000.0, rho_p=RHO_P):
    def balance(v):
        re = rho * d * v / mu
        cd = 24 / re * (1 + 0.15 * re**0.687)
        weight = (rho_p - rho) * 9.81 * math.pi * d**3 / 6
        return 0.5 * rho * cd * math.pi * d * d / 4 * v * v - weight
    return brentq(balance, 1e-12, 10.0)


def test_one_way_settling_reaches_schiller_naumann_terminal_velocity(comm):
    """d = 1 mm, Re_t ≈ 0.8: terminal velocity from the SN balance (with the buoyancy carried
    by the hydrostatic ∇p of the fluid) to 1e-6, and the Stokes-like approach."""
    d, mu = 1e-3, 0.1
    t, v, cm, _ = _settling(comm, "one-way", d, mu, 2e-3, 40)
    vt = _terminal_sn(d, mu)
    assert v[-1] == pytest.approx(vt, rel=1e-6)
    assert cm.summary()["particle_steps_outside_mesh"] == 0


def test_one_way_transient_has_the_stokes_time_constant(comm):
    """d = 0.2 mm in μ = 0.1 Pa s (Re_t ≈ 4e-4): v = v_t (1 - exp(-t/τ)), τ = ρ_p d²/(18 μ)
    (no added mass modelled); fluid steps of τ/20, each of many implicit DEM sub-steps."""
    d, mu = 2e-4, 0.1
    tau = RHO_P * d * d / (18 * mu)
    t, v, _, _ = _settling(comm, "one-way", d, mu, tau / 20, 60)
    vt = _terminal_sn(d, mu)
    exact = vt * (1 - np.exp(-t / tau))
    assert np.max(np.abs(v - exact)) < 0.01 * vt


def test_a_coarse_grained_parcel_settles_as_the_particle_it_stands_for(comm):
    """A parcel of l = 4 (d = 0.8 mm) standing for 64 spheres of 0.2 mm: the same v(t) as the
    0.2 mm sphere of the test above, within 1 % of v_t (1 - exp(-t/τ)); as a 0.8 mm sphere it
    would settle 15.7 times faster."""
    d, mu, cg = 2e-4, 0.1, 4.0
    tau = RHO_P * d * d / (18 * mu)
    t, v, _, _ = _settling(comm, "one-way", cg * d, mu, tau / 20, 60, coarse_graining=cg)
    vt = _terminal_sn(d, mu)
    assert np.max(np.abs(v - vt * (1 - np.exp(-t / tau)))) < 0.01 * vt
    assert _terminal_sn(cg * d, mu) > 15 * vt  # what the test would see without the scaling


def test_virtual_mass_lengthens_the_time_constant_by_the_added_mass(comm):
    """The same sphere with the virtual mass (C_vm = 1/2) at ρ_p/ρ = 1.2, where it matters:
    τ = (ρ_p + ρ/2) d²/(18 μ), 42 % longer than without it, the terminal velocity unchanged;
    v(t) within 1 % of v_t (1 - exp(-t/τ)), and 10 % away from the curve without added mass."""
    d, mu, rho_p = 2e-4, 0.1, 1200.0
    tau = (rho_p + 0.5 * 1000.0) * d * d / (18 * mu)
    t, v, _, _ = _settling(comm, "one-way", d, mu, tau / 20, 60, rho_p=rho_p,
                           forces=("drag:schiller-naumann", "pressure-gradient", "virtual-mass"))
    vt = _terminal_sn(d, mu, rho_p=rho_p)
    exact = vt * (1 - np.exp(-t / tau))
    assert np.max(np.abs(v - exact)) < 0.01 * vt
    without = vt * (1 - np.exp(-t * 18 * mu / (rho_p * d * d)))
    assert np.max(np.abs(v - without)) > 0.1 * vt


def test_basset_force_gives_the_analytic_settling_history(comm):
    """The sphere of the virtual-mass test (ρ_p/ρ = 1.2, Re_t ≈ 1e-4) with the Basset force
    too: v(t) over 10 τ against the exact solution of the Basset-Boussinesq-Oseen equation
    (tests/exact.py), with the whole history and 20 DEM sub-steps per fluid step: within
    0.5 % of v_t at fluid steps of τ/20 (measured 0.34 %), first order (twice that at τ/10).
    The history slows the approach to v_t (0.72 v_t at 10 τ), so the curve without it is
    20 % away.  A window of 2 steps with the exponential tail beyond it gives the whole
    history's v(t) to 1e-4 v_t (cutting the tail at 20 steps instead errs by 24 %)."""
    from exact import settling_with_basset

    d, mu, rho, rho_p = 2e-4, 0.1, 1000.0, 1200.0
    vol = math.pi * d**3 / 6
    m1 = (rho_p + 0.5 * rho) * vol
    tau = m1 / (3 * math.pi * mu * d)
    forces = ("drag:schiller-naumann", "pressure-gradient", "virtual-mass", "basset")
    vt = _terminal_sn(d, mu, rho_p=rho_p)
    err, runs = {}, {}
    for per, history in ((10, 100), (20, 200), (20, 2)):
        t, v, _, _ = _settling(comm, "one-way", d, mu, tau / per, 10 * per, rho_p=rho_p,
                               forces=forces, basset_steps=history, sub_steps=20)
        exact = settling_with_basset(t, 1 / tau, 1.5 * d * d * math.sqrt(math.pi * rho * mu) / m1,
                                     (rho_p - rho) * 9.81 * vol / m1)
        err[per, history] = np.max(np.abs(v - exact)) / vt
        runs[per, history] = (t, v, exact)
    assert err[20, 200] < 0.005
    assert 1.7 < err[10, 100] / err[20, 200] < 2.3
    t, v, exact = runs[20, 200]
    assert np.max(np.abs(v - vt * (1 - np.exp(-t / tau)))) > 0.2 * vt
    assert np.max(np.abs(runs[20, 2][1] - v)) < 1e-4 * vt


@pytest.mark.parametrize("forces, ratio", [
    (("pressure-gradient", "virtual-mass"), 1.5 / 1.0),  # (1 + C) ρ / (ρ_p + C ρ)
    (("pressure-gradient",), 1000.0 / 500.0)])           # ρ / ρ_p
def test_a_light_sphere_in_a_uniformly_accelerating_liquid(comm, forces, ratio):
    """Plug flow accelerating at a (linear inlet ramp, slip walls; ∇p = -ρ a): a sphere of
    ρ_p = ρ/2 without drag accelerates at (1 + C_vm) ρ/(ρ_p + C_vm ρ) a = 1.5 a with the
    virtual mass (the fluid's Du/Dt held, the added mass in the kick) and at ρ/ρ_p a = 2 a
    without it (Auton, Hunt & Prud'homme 1988); to 1e-9 at every step."""
    from meshes.benchmarks import box

    tm = box(comm, [0, 0, 0], [0.02, 0.01, 0.01], [4, 2, 2])
    a, dt = 0.01, 0.01
    params = FluidParams(density=1000.0, viscosity=1e-3, dt=dt, scheme="bdf1")
    inlet = VelocityInlet(velocity=a * 1.0, direction=(1.0, 0.0, 0.0), ramp_time=1.0,
                          ramp="linear", rim="inlet")
    bnd = {"xmin": inlet, "xmax": Outlet(), **{k: Slip() for k in ("ymin", "ymax", "zmin", "zmax")}}
    ps = ParticleSet()
    ps.add([(0.01, 0.005, 0.005)], radius=5e-4, density=500.0)
    dem = DEMSolver(ps, _materials(), gravity=(0.0, 0.0, 0.0), pair_contacts=False)
    cm = CouplingManager(tm.mesh, tm.facet_tags, tm.facet_names, params, bnd, dem,
                         CouplingConfig(mode="one-way", forces=forces))
    v = []
    for _ in range(12):
        cm.step(dt)
        v.append(ps.v[0].copy())
    acc = np.diff(np.array(v), axis=0) / dt
    assert np.allclose(acc[:, 0], ratio * a, rtol=1e-9, atol=0)
    assert np.allclose(acc[:, 1:], 0.0, atol=1e-9 * a)


def test_two_way_settling_sphere_in_a_large_box(comm):
    """The sphere (d = 0.25 mm) is 1/16 of a cell: its own wake (the source term) and α_f
    change its terminal velocity by less than 1 % (measured -0.16 %); at it, the fluid's whole
    force on the sphere (drag and pressure gradient, history column ``Fp_z``) is its weight."""
    d, mu = 2.5e-4, 0.01
    t, v, cm, _ = _settling(comm, "two-way", d, mu, 2e-3, 50)
    vt = _terminal_sn(d, mu)
    assert v[-1] == pytest.approx(vt, rel=0.01)
    assert cm.momentum_balance() < 1e-10
    weight = RHO_P * np.pi / 6 * d**3 * -G[2]
    assert cm.last_fluid_force[:2] == pytest.approx([0, 0], abs=1e-3 * weight)
    assert cm.last_fluid_force[2] == pytest.approx(weight, rel=0.01)


@pytest.mark.mpi
def test_parallel_two_way_settling_matches_the_serial_run(comm):
    """The sphere falls through the rank boundary (both ranks own it in turn); its velocity
    history matches the serial run to the fluid solver's round-off."""
    d, mu = 2.5e-4, 0.01
    tm = _box(comm)
    x0 = _start_above_a_rank_boundary(tm, comm)
    _, v, cm, owners = _settling(comm, "two-way", d, mu, 2e-3, 30, start=x0, tm=tm)
    ser = None
    if comm.rank == 0:
        ser = _settling(dx.MPI.COMM_SELF, "two-way", d, mu, 2e-3, 30, start=x0)[1]
    ser = comm.bcast(ser, root=0)
    assert np.allclose(v, ser, rtol=1e-8, atol=0)
    if comm.size > 1:
        assert len(set(owners)) > 1
    assert cm.momentum_balance() < 1e-10


# --- a fixed bed ----------------------------------------------------------------------------------
def _bed(comm, method, velocities, steps=25, drag="explicit", dt=2e-4):
    """A bed of frozen 0.5 mm spheres on a lattice (ε = 0.5) filling a 1 cm square column from
    z = 1 to 3 cm; plug flow (slip side walls) at superficial velocity U from below; Δp/L between
    two points 4 mm inside the bed (a 1 cm bed, 2.5 mm inside, is still within the smeared bed
    ends: -5 % smoothed, +3.5 % sample points)."""
    W, d, eps_t = 0.01, 5e-4, 0.5
    tm = generators.load("closed-box", comm, lx=W, ly=W, lz=0.04, level=0)
    s = W / 20
    sz = math.pi / 6 * d**3 / (s * s * (1 - eps_t))
    xs = s * (np.arange(20) + 0.5)
    nz = int(round(0.02 / sz))
    zs = 0.01 + sz * (np.arange(nz) + 0.5)
    X = np.stack(np.meshgrid(xs, xs, zs, indexing="ij"), -1).reshape(-1, 3)
    eps = 1 - len(X) * math.pi / 6 * d**3 / (W * W * nz * sz)
    ps = ParticleSet(len(X))
    ps.add(X, radius=d / 2, density=RHO_P)
    dem = DEMSolver(ps, _materials(), pair_contacts=False)
    out = []
    for U in velocities:
        params = FluidParams(density=1000.0, viscosity=1e-3, dt=dt, scheme="bdf1")
        bnd = {"zmin": VelocityInlet(velocity=U), "zmax": Outlet(),
               **{k: Slip() for k in ("xmin", "xmax", "ymin", "ymax")}}
        cfg = CouplingConfig(mode="two-way", forces=("drag:gidaspow", "pressure-gradient"),
                             void_fraction=method, frozen_particles=True, smoothing_length=2 * d,
                             drag=drag,
                             particle_velocity="cell-mean" if drag == "implicit" else "point")
        cm = CouplingManager(tm.mesh, tm.facet_tags, tm.facet_names, params, bnd, dem, cfg)
        probe = PointProbe(tm.mesh, [[W / 2, W / 2, 0.014], [W / 2, W / 2, 0.026]])
        for _ in range(steps):
            cm.step(params.dt)
        p = probe(cm.fluid.pressure())[:, 0]
        ergun = (150 * 1e-3 * U * (1 - eps) ** 2 / (eps**3 * d * d)
                 + 1.75 * 1000.0 * U * U * (1 - eps) / (eps**3 * d))
        out.append(((p[0] - p[1]) / 0.012 / ergun - 1, cm.momentum_balance()))
    return out


@pytest.mark.mpi
@pytest.mark.parametrize("method, tol", [("smoothed", 0.01), ("sample-points", 0.03)])
def test_fixed_bed_pressure_drop_is_ergun(comm, method, tol):
    """Re_p = 0.5 and 25 (viscous and inertial Ergun terms), Gidaspow drag, model A: Δp/L within
    3 % of Ergun (measured: smoothed -0.4 % and -0.5 %, with the cell load -0.6 %; sample points
    1.1-1.6 %); the source
    integral balances the particle forces to round-off, on 1 and on 2 ranks (sample points
    straddle the rank boundary there)."""
    for err, balance in _bed(comm, method, (1e-3, 5e-2)):
        assert abs(err) < tol
        assert balance < 1e-10


AMPLIFYING = "fluid-particle exchange has amplified"  # the run's warning (coupled_run.py)


def _bed_benchmark():
    """benchmarks/fluidised_bed.py: the bed scene's edits, Richardson-Zaki, the measurement."""
    import importlib
    import sys

    here = os.path.join(os.path.dirname(os.path.dirname(__file__)), "benchmarks")
    if here not in sys.path:
        sys.path.insert(0, here)
    return importlib.import_module("fluidised_bed")


@pytest.mark.slow
def test_liquid_fluidised_bed_expands_to_richardson_zaki(tmp_path):
    """scenes/fluidised_bed.toml (3840 glass spheres of 0.5 mm in a 1 cm column, U = 0.3 u_t,
    four-way, the continuity exchange, each particle's own voidage for its drag, PSPG's τ_M
    bounded by 0.175 ms; 3 s): over the last second the bed's voidage (from its height) within
    5 % of Richardson-Zaki's 0.760 (measured 0.762, +0.3 %), the fluid carries the bed (the
    distributor less than 2 % of its buoyant weight; measured 0.0003) and the pressure drop
    over the bed, from the inlet's force less the hydrostatic part, within 2 % of that weight
    (measured -0.10 %).  The means over cross-sections below and above the bed read +9.1 %:
    the P1 pressure overshoots at the bed's ends with this τ_M (+6 % with 0.25 ms, +12.5 %
    with 0.125 ms in the benchmark), so they are held to 15 %."""
    from coupling.app.run import run_scene
    from coupling.app.scene import load_scene

    bench = _bed_benchmark()
    sc = load_scene(bench.SCENE)
    out = tmp_path / "out"
    said = []
    summary = run_scene(sc, output_dir=str(out), comm=dx.MPI.COMM_WORLD, log=said.append)
    assert summary["cell_to_particle_volume"] > 30
    U = 5.084e-3  # the scene's inlet
    u_t = bench.terminal_velocity()
    eps_rz = float(bench.richardson_zaki(U / u_t, u_t))
    assert U / u_t == pytest.approx(0.3, rel=1e-3) and eps_rz == pytest.approx(0.760, abs=1e-3)
    m = bench.measure(sc, str(out))
    assert m["frames"] >= 10
    assert abs(m["eps"] / eps_rz - 1) < 0.05, (m, eps_rz, bench.drag_law_equilibrium(U))
    # the run does not warn of an amplifying exchange (the continuity exchange damps by
    # construction; the held one ran at 1.2 over the last 1.5 s, 1.68 at most)
    assert not [m for m in said if AMPLIFYING in m]
    assert m["floor_over_weight"] < 0.02, m
    assert abs(m["dp_over_weight"] - 1) < 0.02, m
    assert abs(m["dp_section_over_weight"] - 1) < 0.15, m


def _dense_bed(tmp_path, end_time, exchange):
    """The bed of scenes/fluidised_bed.toml at U = 0.25 U_mf (Wen-Yu; 5.6e-5 m/s): it settles
    from its lattice (ε 0.665) into a packed bed.  Returns the run's messages and history."""
    from coupling.app.run import run_scene
    from coupling.app.scene import load_scene

    bench = _bed_benchmark()  # (the scene as these were measured: the cell voidage, τ_M of Δt)
    text = bench._scene_text(5.566e-5, exchange,
                             [("end_time = 3.0", f"end_time = {end_time}"), *bench.CELL_VOIDAGE])
    path = tmp_path / "bed.toml"
    path.write_text(text)
    said = []
    run_scene(load_scene(str(path)), output_dir=str(tmp_path / "out"), comm=dx.MPI.COMM_WORLD,
              log=said.append)
    with open(tmp_path / "out" / "history.csv") as f:
        rows = list(csv.DictReader(f))
    return said, {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


@pytest.mark.slow
def test_a_dense_bed_whose_exchange_amplifies_is_warned_about(tmp_path):
    """The held exchange: the drag relaxes the settling bed's particles within the 2 ms step
    and the exchange amplifies (median particle 1.1 after 0.15 s, 1.7 after 0.3 s, 3.5 at 1 s;
    the pressure below the bed swings by ±1300 Pa at 0.6 s, ±3000 Pa at 1 s): the run warns
    once the median has stayed above 1.8 for 100 steps (measured: at t = 0.626 s)."""
    said, _ = _dense_bed(tmp_path, 0.8, "held")
    warned = [m for m in said if AMPLIFYING in m]
    assert len(warned) == 1 and "for 100 fluid steps" in warned[0]


@pytest.mark.slow
def test_the_continuity_exchange_lets_a_dense_bed_settle_calmly(tmp_path):
    """The same bed with ``exchange = "continuity"``: it settles and packs (mean particle
    velocity -1.9 mm/s at 0.3-0.6 s, below 1e-4 m/s at 1.5 s); the amplification stays below 1
    (measured 0.03 at the start, 1e-13 once packed).  The pressure drop over the bed, less the
    hydrostatic part, alternates from step to step once the bed packs (its particles rattle at
    up to 4 mm/s while their mean settles at 4e-5 m/s, and ∂α/∂t drives the pressure), so
    single steps are no measure of it: averaged over 10 steps (20 ms) it stays within the
    physical 0 ... 1 x the bed's buoyant weight per area, with 10 % for the P1 pressure's
    overshoot at the bed's ends (+9 % in the fluidised bed above), and its step-to-step jumps
    below 5 x that weight (the held exchange swings by 80 x at 1 s).  Measured in three
    realisations (the inlet velocity changed by ±1e-4 relative): the average 0.07-0.10 ...
    1.019, the jumps at most 2.8-3.5 x, the single steps -1.6 ... 2.2 x."""
    said, h = _dense_bed(tmp_path, 1.5, "continuity")
    assert not [m for m in said if AMPLIFYING in m]
    assert h["exchange_amplification"].max() < 1.0
    bench = _bed_benchmark()
    weight = 3840 * bench._weight() / bench.AREA  # 37 Pa
    bed = (h["dp"] - bench.RHO * bench.G * 0.023) / weight  # probes 23 mm apart
    mean = np.convolve(bed, np.ones(10) / 10, mode="valid")
    assert mean.min() > 0.0 and mean.max() < 1.1, (mean.min(), mean.max())
    assert np.abs(np.diff(bed)).max() < 5.0, np.abs(np.diff(bed)).max()
    assert abs(h["vz_mean"][-1]) < 1e-4 < abs(h["vz_mean"][h["t"] < 0.6]).max()


@pytest.mark.mpi
def test_implicit_drag_takes_ten_times_the_explicit_limit(comm):
    """dt_f = 2 ms, 5-10x beyond the explicit source's limit: stable, Ergun within 3 % (the
    particles see the smoothed velocity here; measured -0.6 %, -1.0 % after 16 steps, with the
    cell load -0.8 %, -1.2 %), and
    the fluid is given the particles' drag to round-off (measured 4e-14)."""
    for err, balance in _bed(comm, "smoothed", (1e-3, 5e-2), steps=16, drag="implicit", dt=2e-3):
        assert abs(err) < 0.03
        assert balance < 1e-10


def _stiff_cloud_exchange(comm, drag, steps=6, dt=1e-4, threshold=0.0, extra=(), voidage="cell"):
    """1331 SiC spheres of 100 µm (9 % solids) moving at 0.3 m/s (± 0.1) through oil
    of 0.05 Pa s at rest, drag alone, no gravity: m/β = 4e-5 s, so each fluid step of 1e-4 s
    (2.5 relaxation times) nearly stops them; one more leaves the mesh through a side wall.
    Returns the momentum the fluid was given over the run (its sources, integrated) and what
    the particles lost (Σ m Δv)."""
    W, H, n_side, d = 0.002, 0.006, 11, 1e-4
    tm = generators.load("closed-box", comm, lx=W, ly=W, lz=H, level=0)
    rng = np.random.default_rng(3)
    c = W / n_side * (np.arange(n_side) + 0.5)
    X = np.stack(np.meshgrid(c, c, 0.002 + c), -1).reshape(-1, 3)
    X += rng.uniform(-1, 1, X.shape) * 0.45 * (W / n_side - d)
    v0 = np.array([0.3, 0.0, 0.0]) + rng.normal(0, 0.1, X.shape)
    # and one that leaves through a side wall (no DEM walls) in the first step, with the drag
    # the implicit term had given its cells (it stops within 4.0e-5 m: started 4e-5 from the
    # wall it ended 4e-7 short of it on one machine, so it starts 1e-5 from it)
    X, v0 = np.vstack([X, [W - 1e-5, 1e-3, 4.1e-3]]), np.vstack([v0, [2.0, 0.0, 0.0]])
    ps = ParticleSet(len(X))
    ps.add(X, radius=d / 2, density=3200.0, v=v0)
    mt = MaterialTable([Material("p", density=3200.0, poisson=0.25, youngs=1e6)],
                       {("p", "p"): Interaction(0.5)})
    dem = DEMSolver(ps, mt, pair_contacts=False)
    params = FluidParams(density=900.0, viscosity=0.05, dt=dt, scheme="bdf1")
    bnd = {"zmin": VelocityInlet(velocity=0.0), "zmax": Outlet(),
           **{k: Slip() for k in ("xmin", "xmax", "ymin", "ymax")}}
    cm = CouplingManager(tm.mesh, tm.facet_tags, tm.facet_names, params, bnd, dem,
                         CouplingConfig(mode="two-way", forces=("drag:di-felice",) + extra,
                                        drag=drag, void_fraction="sample-points",
                                        implicit_threshold=threshold, drag_voidage=voidage))
    p0 = (ps.view("mass")[:, None] * ps.view("v")).sum(axis=0)
    fluid = np.zeros(3)
    balance = []
    for _ in range(steps):
        cm.step(dt)
        balance.append(cm.momentum_balance())
        fluid += dt * cm.vf.source_integral()
        if drag == "implicit":
            fluid += dt * cm._paid  # the implicit term of this step's solve
    if drag == "implicit":
        fluid -= dt * cm._paid  # paid for a step the particles have not taken yet
    assert np.all(ps.view("alive"))
    # under MPI each rank holds the particles in its cells now
    p1 = comm.allreduce((ps.view("mass")[:, None] * ps.view("v")).sum(axis=0), op=dx.MPI.SUM)
    x = ps.view("x")
    left = x[:, 0] > W
    assert comm.allreduce(int(np.count_nonzero(left))) >= 1  # (its wake takes others along)
    vmax = comm.allreduce(float(np.abs(ps.view("v")[~left]).max(initial=0.0)), op=dx.MPI.MAX)
    return fluid, p0 - p1, max(balance), vmax, cm.max_relaxation


@pytest.mark.mpi
@pytest.mark.parametrize("drag, threshold, extra, voidage", [
    ("implicit", 0.0, (), "cell"), ("implicit", 0.05, (), "cell"), ("explicit", 0.0, (), "cell"),
    ("implicit", 0.0, ("basset", "virtual-mass"), "cell"), ("implicit", 0.0, (), "kernel")])
def test_stiff_particles_give_the_fluid_exactly_the_momentum_they_lose(comm, drag, threshold,
                                                                        extra, voidage):
    """Far beyond the particles' relaxation (dt_f = 2.5 m/β): what the fluid is given over
    the run equals what the particles lose, to round-off, on 1 and 2 ranks; the particles
    come to the fluid's velocity (stable).  The explicit source passes the default relaxation
    limit (1): its number reads the impulse per unit slip, m γ/dt_f, which stays below the mass
    ratio (0.87 in the densest cell; read with β, as before, 4.3).  With
    ``implicit_threshold`` = 0.05 the implicit term takes only the share above dt_f K/(ρ α_f) =
    0.05 (the particles' reach 0.76), the same.  The earlier schemes gave the fluid the drag at
    the particles' velocity at the step's end, nearly the fluid's: 6.6 % of that momentum with the
    implicit drag (β (v - u) with the fluid's new u), 7.1 % with the explicit source.  With the
    Basset force (and the virtual mass) the fluid takes their reactions too, the same; and
    with the particle-scale voidage (``drag_voidage = "kernel"``: the fluid's implicit term
    then acts on the cell's flux over each particle's voidage)."""
    fluid, lost, balance, vmax, r = _stiff_cloud_exchange(comm, drag, threshold=threshold,
                                                          extra=extra, voidage=voidage)
    if threshold:
        assert r > 2 * threshold  # the split is active
    assert np.linalg.norm(fluid - lost) < 1e-10 * np.linalg.norm(lost), (fluid, lost)
    assert balance < 1e-10
    # from 0.3 m/s: every particle has let go of its momentum (more slowly with the Basset
    # force's t^-1/2 memory of the slip)
    assert vmax < (0.15 if "basset" in extra else 0.05)


def test_an_explicit_source_refuses_a_fluid_step_beyond_the_drag_relaxation(comm):
    with pytest.raises(CouplingError, match=r"fluid.dt = 0.05 s: the particle drag relaxes"):
        W, d = 0.01, 5e-4
        tm = generators.load("closed-box", comm, lx=W, ly=W, lz=0.03, level=0)
        xs = np.linspace(0.001, 0.009, 12)
        X = np.stack(np.meshgrid(xs, xs, xs + 0.01, indexing="ij"), -1).reshape(-1, 3)
        ps = ParticleSet(len(X))
        ps.add(X, radius=d / 2, density=RHO_P)
        dem = DEMSolver(ps, _materials(), pair_contacts=False)
        params = FluidParams(density=1000.0, viscosity=1e-3, dt=0.05, scheme="bdf1")
        bnd = {"zmin": VelocityInlet(velocity=0.01), "zmax": Outlet(),
               **{k: Slip() for k in ("xmin", "xmax", "ymin", "ymax")}}
        cm = CouplingManager(tm.mesh, tm.facet_tags, tm.facet_names, params, bnd, dem,
                             CouplingConfig(mode="two-way", forces=("drag:gidaspow",),
                                            frozen_particles=True))
        for _ in range(3):
            cm.step(params.dt)


# --- hard cases -----------------------------------------------------------------------------------
def _cloud(comm, n_side, d, rho_p, fluid, U, cfg, steps, dt, box=(0.01, 0.01, 0.03), z0=0.01):
    """A jittered cloud of n_side³ spheres in a column with inflow U from below."""
    W, _, H = box
    tm = generators.load("closed-box", comm, lx=W, ly=box[1], lz=H, level=0)
    s = W / n_side
    rng = np.random.default_rng(3)
    c = s * (np.arange(n_side) + 0.5)
    X = np.stack(np.meshgrid(c, c, z0 + c), -1).reshape(-1, 3)
    X += rng.uniform(-1, 1, X.shape) * 0.45 * max(s - d, 0.0)
    ps = ParticleSet(len(X))
    ps.add(X, radius=d / 2, density=rho_p)
    mt = MaterialTable([Material("p", density=rho_p, poisson=0.25, youngs=1e6)],
                       {("p", "p"): Interaction(0.5, friction=0.1)})
    dem = DEMSolver(ps, mt, gravity=G, pair_contacts=cfg.mode == "four-way")
    params = FluidParams(density=fluid[0], viscosity=fluid[1], dt=dt, scheme="bdf1", gravity=G)
    bnd = {"zmin": VelocityInlet(velocity=U), "zmax": Outlet(),
           **{k: Slip() for k in ("xmin", "xmax", "ymin", "ymax")}}
    cm = CouplingManager(tm.mesh, tm.facet_tags, tm.facet_names, params, bnd, dem, cfg)
    for _ in range(steps):
        cm.step(dt)
    u = cm.fluid.velocity().x.array
    return cm, ps, u


def test_hard_case_seed_particles_in_oil(comm):
    """The reference study's particles: d = 100 µm SiC (3200 kg/m³) in oil (900 kg/m³,
    μ = 0.005 Pa s): relaxation time 3.6e-4 s, four-way, 9 % solids (the seed holds 10-15 %),
    impulsive inflow of 1 m/s, every force on; fluid steps of 1e-4 s with implicit drag.
    Particles follow the liquid without NaN or blow-up."""
    cfg = CouplingConfig(mode="four-way", forces=("drag:di-felice", "pressure-gradient",
                                                  "saffman", "magnus", "rotational-drag",
                                                  "virtual-mass", "basset"),
                         drag="implicit", void_fraction="sample-points")
    cm, ps, u = _cloud(comm, 11, 1e-4, 3200.0, (900.0, 0.005), 1.0, cfg, 10, 1e-4,
                       box=(0.002, 0.002, 0.006), z0=0.002)
    v = ps.view("v")[ps.view("alive")]
    assert np.all(np.isfinite(v)) and np.all(np.isfinite(u))
    assert np.abs(v).max() < 1.5 * np.abs(u).max() + 0.1
    assert cm.summary()["particle_steps_outside_mesh"] == 0


def test_hard_case_dense_packing_and_particles_larger_than_cells(comm):
    """α_f pushed to and below its bound: 1.6 mm spheres at 45 % solids in 1.7 mm cells (the
    centred method puts a whole sphere into one cell, α_p > 1 there).  The bound holds α_f at
    0.3, is counted, and the flow stays finite."""
    cfg = CouplingConfig(mode="four-way", forces=("drag:gidaspow", "pressure-gradient"),
                         drag="implicit", void_fraction="centred", alpha_min=0.3)
    cm, ps, u = _cloud(comm, 5, 1.6e-3, 2500.0, (1000.0, 1e-3), 0.01, cfg, 5, 1e-3)
    assert cm.vf.bound_hits > 0 and cm.vf.alpha.x.array.min() >= 0.3
    assert np.all(np.isfinite(u)) and np.all(np.isfinite(ps.view("v")))


# --- insertion past the particle set's capacity, under the fluid's ownership ----------------------
def _inserted_heap(comm, tm, capacity):
    """A layer of 1 mm spheres on the box's floor (wall contacts open), frozen quiescent liquid
    (one-way), then three insertions (20, 40, 80 spheres, every rank the same ones before the
    fluid's ownership keeps its own) between two steps, growing each rank's set from
    ``capacity`` rows several times; the spheres of every rank by id afterwards."""
    from dem import Walls
    from dem.insertion import Box, Inserter, SizeDistribution

    params = FluidParams(density=1000.0, viscosity=1e-3, dt=1e-3, scheme="bdf1", gravity=G,
                         steady=True)
    ps = ParticleSet(capacity=capacity)
    g = np.arange(1.5e-3, 0.019, 2.5e-3)
    ps.add(np.stack(np.meshgrid(g, g[:3], [5e-4]), -1).reshape(-1, 3)[:12], radius=5e-4,
           density=RHO_P)
    dem = DEMSolver(ps, _materials(), Walls().box((0, 0, 0), (0.02, 0.02, 0.04)), gravity=G,
                    pair_contacts=False)
    cm = CouplingManager(tm.mesh, tm.facet_tags, tm.facet_names, params,
                         {k: NoSlip() for k in tm.facet_names}, dem,
                         CouplingConfig(mode="one-way", forces=("drag:di-felice",)))
    ins = Inserter(Box((1e-3, 1e-3, 0.01), (0.019, 0.019, 0.035)), rate=1e5,
                   velocity=(0, 0, -0.1), size=SizeDistribution("constant", d=1e-3),
                   density=RHO_P, seed=4)
    cm.initialise()
    for _ in range(3):
        cm.step(params.dt)
    layer_contacts = comm.allreduce(int(np.count_nonzero(dem.wfeat[:dem.particles.n] >= 0)))
    for k in (20, 40, 80):
        near = cm.particles_near(*ins.reach(k / ins.rate)) if comm.size > 1 else None
        ins.insert(dem.particles, k / ins.rate, existing=near)
    grown = comm.allreduce(dem.particles.capacity, op=dx.MPI.MIN)
    for _ in range(3):
        cm.step(params.dt)
    p = dem.particles
    mine = np.column_stack([p.view("gid"), p.view("x"), p.view("v"), p.view("omega")])
    every = np.vstack(comm.allgather(mine))
    return every[np.argsort(every[:, 0])], layer_contacts, grown


@pytest.mark.mpi
def test_insertion_past_the_capacity_under_the_fluid_ownership_changes_nothing(comm):
    """The coupled run's path (insert on every rank, then the step locates, hands over and
    rebuilds): each rank's set grows 16 -> 256 rows between two rebuilds while the layer's
    wall contacts are open, and the result equals that of sets with room for everything from
    the start (the DEM's capacity crash of make run): bitwise on one rank; on two, to 1e-9
    (m, m/s, 1/s), since MUMPS on 2 ranks sums in the order messages arrive, so two identical
    runs already differ (measured up to 5e-12; lost wall contacts would move the layer by
    orders of magnitude more)."""
    tm = _box(comm)
    ref, _, _ = _inserted_heap(comm, tm, capacity=4096)
    got, contacts, grown = _inserted_heap(comm, tm, capacity=16)
    assert contacts >= 12 and grown >= 256
    assert len(got) == 152 and np.array_equal(got[:, 0], ref[:, 0])
    if comm.size == 1:
        assert np.array_equal(got, ref)
    else:
        assert np.abs(got - ref).max() < 1e-9
