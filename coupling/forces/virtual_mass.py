"""Virtual (added) mass of a sphere, F = C_vm ρ V_p (Du/Dt - dv/dt) with C_vm = 1/2 (Auton, Hunt
& Prud'homme 1988, J. Fluid Mech. 197:241, eq. 4.14, which takes the fluid's material
acceleration Du/Dt).  The ρ V_p C_vm Du/Dt part is held over the fluid step; the -m_a dv/dt part
goes into the DEM kick as an added mass m_a = C_vm ρ V_p, so it stays implicit (a light particle,
ρ_p << ρ, would be unstable with it explicit).  C_vm is the dilute value; dense suspensions raise
it (Zuber 1964: C_vm (1 + 2 α_p)/α_f), which is not modelled."""

from numba import njit

C_VM = 0.5


@njit(cache=True)
def added_mass(vp, rho):
    return C_VM * rho * vp


@njit(cache=True)
def force(vp, rho, accel, out):
    """The held part, C_vm ρ V_p Du/Dt."""
    for k in range(3):
        out[k] += C_VM * rho * vp * accel[k]
