"""The ``iterative`` preset in 3D (field-split Schur complement: PCD on the pressure for Taylor-Hood
P2-P1, selfp or PCD plus selfp for the stabilised P1-P1, smoothed aggregation with ILU smoothing
on the velocity) on a duct flow at Re 25 that develops from a parabolic-per-direction inflow:
the direct solution to solver tolerance, serially and on 2 ranks, in a number of Krylov
iterations per Newton step that stays bounded as the mesh is refined."""

import numpy as np
import pytest

import fem_fluid as ff
from fem_fluid import dolfinx_api as dx
from meshes.benchmarks import box

WALLS = ("ymin", "ymax", "zmin", "zmax")


def duct(comm, n, preset, steady=True, eddy_viscosity=None, element="P2-P1", schur="auto", **kw):
    tm = box(comm, [0.0, 0.0, 0.0], [1.0, 0.25, 0.25], [4 * n, n, n])
    bcs = {"xmin": ff.VelocityInlet(profile="parabolic", velocity=1.0), "xmax": ff.Outlet(),
           **{w: ff.NoSlip() for w in WALLS}}
    params = ff.FluidParams(density=1.0, viscosity=0.01, element=element, steady=steady,
                            solver=ff.SolverOptions(preset=preset, schur=schur), **kw)
    mu_t = None
    if eddy_viscosity is not None:  # a DG0 field of the given expression in x
        mu_t = dx.dolfinx.fem.Function(dx.functionspace(tm.mesh, dx.element("DG", tm.mesh, 0)))
        mu_t.interpolate(eddy_viscosity)
    s = ff.FluidSolver(tm.mesh, tm.facet_tags, tm.facet_names, params, bcs,
                       eddy_viscosity=mu_t)
    return s, tm


def _relative_difference(comm, a, b):
    num = comm.allreduce(float(np.sum((a - b) ** 2)))
    return np.sqrt(num / comm.allreduce(float(np.sum(b**2))))


@pytest.mark.mpi
def test_taylor_hood_iterative_reproduces_the_direct_solution(comm):
    w = {}
    for preset in ("direct", "iterative"):
        s, _ = duct(comm, 3, preset)
        s.solve_steady()
        assert s.preset == preset
        w[preset] = s.w.x.array[: s.W.dofmap.index_map.size_local].copy()
        if preset == "iterative":  # GAMG aggregates the velocity by node (its 3 components)
            A_u = s.snes.getKSP().getPC().getFieldSplitSubKSP()[0].getOperators()[0]
            assert A_u.getBlockSize() == 3
    # Newton to rtol 1e-9 from the same start: both reach the discrete solution (1e-13 measured)
    assert _relative_difference(comm, w["iterative"], w["direct"]) < 1e-8


@pytest.mark.mpi
def test_taylor_hood_krylov_iterations_bounded_under_refinement(comm):
    """Krylov iterations per Newton step on meshes of h, h/1.5, h/2 (37, 40, 41 measured
    serially; 40 and 42 on 2 ranks): within the 30 % growth per halving of h that a
    mesh-independent preconditioner must keep."""
    per_step = []
    for n in (2, 3, 4):
        s, _ = duct(comm, n, "iterative")
        s.solve_steady()
        per_step.append(s.stats.linear_iterations / s.stats.newton_iterations)
    assert per_step[-1] < 1.3 * per_step[0], per_step
    assert max(per_step) < 100, per_step  # the preset's 1000 is a safeguard, not a budget


def test_taylor_hood_iterative_transient_steps_match_direct(comm):
    """Transient: the BDF weight enters PCD (Cahouet-Chabard's mass term) and the steps agree
    with the direct solver's."""
    w, per_step = {}, None
    for preset in ("direct", "iterative"):
        s, _ = duct(comm, 2, preset, steady=False, dt=0.02)
        for _ in range(3):
            s.step()
        w[preset] = s.w.x.array[: s.W.dofmap.index_map.size_local].copy()
        per_step = s.stats.linear_iterations / s.stats.newton_iterations
    assert _relative_difference(comm, w["iterative"], w["direct"]) < 1e-8
    assert per_step < 60, per_step


def test_solver_options_leave_the_database_with_the_solver(comm):
    """The preset's options and PCD's inner solvers' defaults live under the solver's prefix and
    go with it (a long run builds solvers again and again: mesh levels, restarts)."""
    import gc

    s, _ = duct(comm, 2, "iterative")
    s.solve_steady()
    prefix = s.options_prefix
    mine = [k for k in dx.PETSc.Options().getAll() if k.startswith(prefix)]
    assert any("pcd_mass_" in k for k in mine) and any("pcd_laplace_" in k for k in mine)
    del s
    gc.collect()
    assert not [k for k in dx.PETSc.Options().getAll() if k.startswith(prefix)]


def test_taylor_hood_iterative_with_a_varying_eddy_viscosity(comm):
    """An eddy viscosity that varies fivefold across the duct: PCD's mass term is weighted by
    1/μ_eff (its own mass matrix) and the solution is the direct one."""
    w = {}
    for preset in ("direct", "iterative"):
        s, _ = duct(comm, 2, preset, eddy_viscosity=lambda x: 0.04 * x[1] / 0.25 + 0.0 * x[0])
        s.solve_steady()
        if preset == "iterative":
            assert s._pcd.Mv is not None
        w[preset] = s.w.x.array[: s.W.dofmap.index_map.size_local].copy()
    assert _relative_difference(comm, w["iterative"], w["direct"]) < 1e-8


@pytest.mark.mpi
def test_p1p1_pcd_plus_selfp_reproduces_the_direct_solution(comm):
    w = {}
    for preset in ("direct", "iterative"):
        s, _ = duct(comm, 3, preset, element="P1-P1", schur="pcd+selfp")
        s.solve_steady()
        w[preset] = s.w.x.array[: s.W.dofmap.index_map.size_local].copy()
    assert type(s._pcd).__name__ == "SchurSum"
    assert _relative_difference(comm, w["iterative"], w["direct"]) < 1e-8


def test_p1p1_pcd_plus_selfp_keeps_the_krylov_count_flat_where_selfp_grows(comm):
    """Krylov iterations per Newton step on meshes of h, h/2, h/3 (serially: selfp 7.0, 10.9,
    14.5; PCD plus selfp 27.0, 32.3, 32.3): selfp's count grows with 1/h (its B diag(F)⁻¹Bᵀ
    underweights the smooth pressure modes), the sum's stays within the 30 % per halving of h.
    With hypre's cycles: GAMG's (the 0.11 wheel has no hypre) give the sum 32, 49 and 61."""
    from fem_fluid.linear import petsc_has

    if not petsc_has("hypre"):
        pytest.skip("without hypre the sum's count grows as selfp's does (docs/fluid.md)")
    growth = {}
    for schur in ("selfp", "pcd+selfp"):
        per_step = []
        for n in (2, 4, 6):
            s, _ = duct(comm, n, "iterative", element="P1-P1", schur=schur)
            s.solve_steady()
            per_step.append(s.stats.linear_iterations / s.stats.newton_iterations)
        growth[schur] = per_step[-1] / per_step[0]
        assert max(per_step) < 100, (schur, per_step)
    assert growth["pcd+selfp"] < 1.3, growth
    assert growth["selfp"] > 1.5 * growth["pcd+selfp"], growth


def test_taylor_hood_refuses_a_selfp_schur_approximation():
    with pytest.raises(ff.FluidError, match=r"solver\.schur.*'selfp'.*Taylor-Hood"):
        ff.FluidParams(element="P2-P1", solver=ff.SolverOptions(schur="selfp"))
    with pytest.raises(ff.FluidError, match=r"schur.*'lsc'.*one of"):
        ff.SolverOptions(schur="lsc")
