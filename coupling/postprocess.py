"""Post-processing of run signals: fluid forces (Strouhal number), particle files, and the
particle-wall contacts of the FPP study (contact maps, uniformity, collision pressure, R* = v·p,
radial texture)."""

from __future__ import annotations

import numpy as np


def up_crossings(t, y, hysteresis: float = 0.25):
    """Times at which a signal rises through its mean, linearly interpolated; a crossing counts
    only after the signal has fallen below the mean by ``hysteresis`` x its half-range, so the
    step-to-step wiggles of a segregated solver's forces cannot add crossings (or maxima)."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    if len(y) < 3:
        return np.array([])
    m = y.mean()
    low = m - hysteresis * 0.5 * (y.max() - y.min())
    armed, out = False, []
    for k in range(1, len(y)):
        armed = armed or y[k - 1] < low
        if armed and y[k - 1] < m <= y[k]:
            out.append(t[k - 1] + (m - y[k - 1]) * (t[k] - t[k - 1]) / (y[k] - y[k - 1]))
            armed = False
    return np.array(out)


def strouhal(t, lift, length: float, velocity: float, t_from: float = 0.0, min_periods: int = 3):
    """Strouhal number St = f L / U of the lift signal after ``t_from``, from the mean period
    between its last ``min_periods + 1`` rises through the mean.  Returns None when fewer than
    ``min_periods`` full periods were seen."""
    t = np.asarray(t, float)
    sel = t >= t_from
    return _strouhal(up_crossings(t[sel], np.asarray(lift, float)[sel]), length, velocity,
                     min_periods)


def _strouhal(tc, length: float, velocity: float, min_periods: int = 3):
    """St from the rises through the mean ``tc`` (None when under ``min_periods`` periods)."""
    if len(tc) < min_periods + 1:
        return None
    return length / (velocity * np.mean(np.diff(tc[-(min_periods + 1):])))


def shedding(t, drag, lift, length: float, velocity: float, t_from: float = 0.0) -> dict:
    """St, the drag and lift maxima over the last full lift period after ``t_from`` (the most
    developed one), and ``cL_max_drift``: how far that lift maximum still differs from the one
    two periods earlier (a run whose shedding has not saturated shows it there; NaN when fewer
    than four periods were seen)."""
    t, drag, lift = (np.asarray(a, float) for a in (t, drag, lift))
    tc = up_crossings(t[t >= t_from], lift[t >= t_from])
    St = _strouhal(tc, length, velocity)

    def period(k):  # samples of the k-th last full lift period
        return (t >= tc[-k - 1]) & (t < tc[-k])

    last = period(1) if len(tc) >= 2 else t >= t_from
    drift = abs(lift[last].max() / lift[period(3)].max() - 1) if len(tc) >= 4 else float("nan")
    return dict(St=St if St is not None else float("nan"), cD_max=float(drag[last].max()),
                cL_max=float(lift[last].max()), cL_max_drift=drift)


def read_particles_vtk(path: str) -> dict:
    """Points and point data of a particle file written by :func:`dem.io.write_vtk`."""
    with open(path) as f:
        lines = f.read().split("\n")
    out = {}
    i = 0
    while i < len(lines):
        w = lines[i].split()
        if w and w[0] == "POINTS":
            m = int(w[1])
            out["x"] = np.loadtxt(lines[i + 1 : i + 1 + m], ndmin=2)
            i += m
        elif w and w[0] == "SCALARS":
            out[w[1]] = np.loadtxt(lines[i + 2 : i + 2 + m], ndmin=1)
            i += m + 1
        elif w and w[0] == "VECTORS":
            out[w[1]] = np.loadtxt(lines[i + 1 : i + 1 + m], ndmin=2)
            i += m
        i += 1
    return out


def bed_voidage(z, radius, area: float, floor: float, core=(0.25, 0.75)) -> dict:
    """A fluidised bed's height above ``floor`` (its surface: where 99 % of the centres lie
    below, plus a radius), its mean voidage over that height and its core voidage over the
    fractions ``core`` of it (away from the distributor and the surface, where cells straddle)."""
    z = np.asarray(z, float)
    r = np.asarray(radius, float) * np.ones_like(z)
    height = float(np.quantile(z, 0.99) + r.mean() - floor)
    solids = float((4 / 3 * np.pi * r**3).sum())
    lo, hi = (floor + c * height for c in core)
    return dict(height=height, eps_mean=1 - solids / (area * height),
                eps_core=1 - float(slab_solid_fraction(z, r, area, [lo, hi])[0]))


def slab_volumes(z, radius, edges) -> np.ndarray:
    """(n, k): the volume of sphere i (centre height z, radius) between the planes edges[k] and
    edges[k+1], each sphere cut exactly by the planes (cap volumes)."""
    z = np.asarray(z, float)[:, None]
    r = np.asarray(radius, float)[:, None]
    s = np.clip(np.asarray(edges, float)[None, :] - z, -r, r)  # plane height from the centre
    below = np.pi * (r**2 * (s + r) - (s**3 + r**3) / 3.0)  # the sphere part below it
    return np.diff(below, axis=1)


def slab_solid_fraction(z, radius, area: float, edges) -> np.ndarray:
    """Solid fraction of horizontal slabs [edges[k], edges[k+1]] of cross-section ``area``, with
    each sphere cut exactly by the slab planes (cap volumes), so slabs may be thinner than a
    particle."""
    vol = slab_volumes(z, radius, edges).sum(axis=0)
    return vol / (area * np.diff(np.asarray(edges, float)))


# --- particle-wall contacts on the workpiece (Ji et al. 2017, sections 4.3-4.4) ---------------------
def load_impacts(path: str, tag: str | None = None, t_from: float = -np.inf) -> dict:
    """Impact records of a run (``impacts.npz``, see :data:`dem.walls.RECORD_COLUMNS`), those on
    the wall ``tag`` (a name) that started at ``t >= t_from``."""
    d = np.load(path)
    tags = [str(t) for t in d["tags"]]
    keep = d["t"] >= t_from
    if tag is not None:
        if tag not in tags:
            return {k: d[k][:0] for k in d.files if k != "tags"}
        keep &= d["tag"].astype(int) == tags.index(tag)
    return {k: d[k][keep] for k in d.files if k != "tags"}


def sector_counts(x, y, radius: float, rings: int = 5, sectors: int = 12) -> np.ndarray:
    """Contact counts in ``rings`` x ``sectors`` cells of equal area on the disk r <= radius
    (ring edges at radius sqrt(k / rings)); points outside are ignored."""
    r = np.hypot(x, y)
    inside = r <= radius
    ring = np.minimum((rings * (r[inside] / radius) ** 2).astype(int), rings - 1)
    phi = np.mod(np.arctan2(y[inside], x[inside]), 2 * np.pi)
    sec = np.minimum((phi / (2 * np.pi) * sectors).astype(int), sectors - 1)
    return np.bincount(ring * sectors + sec, minlength=rings * sectors).reshape(rings, sectors)


def uniformity(x, y, radius: float, rings: int = 5, sectors: int = 12) -> float:
    """Coefficient of variation (std / mean) of the contact counts over equal-area annular
    sectors: 0 for perfectly even contact, larger for patchier; for N contacts thrown at
    random its expected value is about sqrt(cells / N) (Poisson noise), the floor to read it
    against.  NaN without contacts."""
    c = sector_counts(x, y, radius, rings, sectors).ravel().astype(float)
    return float(c.std() / c.mean()) if c.sum() > 0 else float("nan")


def sample_point_stats(rec: dict, centres, radius: float, duration: float) -> dict:
    """Per sample circle (centres (..., 3) on the workpiece, radius in m) over a window of
    ``duration`` s: contact count, mean collision speed |v| = sqrt(vn² + vt²) and mean normal
    speed (m/s), the collision pressure p = Σ normal impulse / (area x duration) (Pa: the
    time-mean normal stress the particles exert there; the seed sums the contact forces in the
    area, section 4.4.3) and the removal measure R* = v p (the seed's Eq. (2), Preston)."""
    c = np.asarray(centres, float).reshape(-1, 3)
    x, y = rec["x"], rec["y"]
    speed = np.hypot(rec["vn"], rec["vt"])
    out = {k: np.zeros(len(c)) for k in ("count", "speed", "vn", "pressure", "removal")}
    area = np.pi * radius**2
    for i, (cx, cy, _) in enumerate(c):
        sel = (x - cx) ** 2 + (y - cy) ** 2 <= radius**2
        n = int(sel.sum())
        out["count"][i] = n
        out["speed"][i] = speed[sel].mean() if n else np.nan
        out["vn"][i] = rec["vn"][sel].mean() if n else np.nan
        out["pressure"][i] = rec["impulse"][sel].sum() / (area * duration)
    out["removal"] = np.nan_to_num(out["speed"]) * out["pressure"]
    shape = np.asarray(centres).shape[:-1]
    return {k: v.reshape(shape) for k, v in out.items()}


def ring_stats(rec: dict, radii, width: float, duration: float) -> dict:
    """As :func:`sample_point_stats` over whole rings r in [r_k - width/2, r_k + width/2]: the
    azimuthal average, with far more contacts than the 2 mm circles when the flow's three-fold
    symmetry makes the rings equivalent."""
    r = np.hypot(rec["x"], rec["y"])
    speed = np.hypot(rec["vn"], rec["vt"])
    radii = np.asarray(radii, float)
    out = {k: np.zeros(len(radii)) for k in ("count", "speed", "vn", "pressure", "removal")}
    for i, rk in enumerate(radii):
        lo, hi = max(rk - width / 2, 0.0), rk + width / 2
        sel = (r >= lo) & (r < hi)
        n = int(sel.sum())
        out["count"][i] = n
        out["speed"][i] = speed[sel].mean() if n else np.nan
        out["vn"][i] = rec["vn"][sel].mean() if n else np.nan
        out["pressure"][i] = rec["impulse"][sel].sum() / (np.pi * (hi**2 - lo**2) * duration)
    out["removal"] = np.nan_to_num(out["speed"]) * out["pressure"]
    return out


def radial_alignment(rec: dict, min_step: float = 1e-3) -> tuple[float, int]:
    """How radial the particles' tracks over the workpiece are: the mean |cos θ| between the
    radial direction and the step from one contact of a particle (same ``gid``) to its next one,
    over steps longer than ``min_step`` (m), weighted by step length.  1 for purely radial
    tracks, 0 for circumferential ones, 2/π = 0.64 for directions at random (the seed's "radial
    texture", Figs. 9-11, as a number).  Returns (value, steps used); NaN without steps."""
    order = np.lexsort((rec["t"], rec["gid"]))
    g, x, y = rec["gid"][order], rec["x"][order], rec["y"][order]
    same = g[1:] == g[:-1]
    dx_, dy_ = (x[1:] - x[:-1])[same], (y[1:] - y[:-1])[same]
    mx, my = (0.5 * (x[1:] + x[:-1]))[same], (0.5 * (y[1:] + y[:-1]))[same]
    step = np.hypot(dx_, dy_)
    r = np.hypot(mx, my)
    keep = (step > min_step) & (r > 0)
    if not keep.any():
        return float("nan"), 0
    cos = np.abs(dx_[keep] * mx[keep] + dy_[keep] * my[keep]) / (step[keep] * r[keep])
    return float(np.average(cos, weights=step[keep])), int(keep.sum())
