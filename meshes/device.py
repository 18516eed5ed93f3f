r"""The fluid-based precision processing (FPP) device of Ji et al. 2017 (J Zhejiang Univ-Sci A
18(12):958, sections 3.1-3.2, Figs. 5, 6, 15) as a parametric gmsh model.

Geometry (z up, the workpiece is the plane z = 0, the device axis is the z axis):

* workpiece: the disk r <= R_w = 0.1 m (the seed's 200 mm overall; its sample points run along a
  radius from 0 to 0.1 m);
* central non-constrained space: the cylinder r <= R_c = 0.04 m (the seed's Fig. 15/16 put the
  non-constrained space at r = 0-0.04 m), from the workpiece up to the tool's ceiling at
  ``chamber_height`` H_c;
* constrained passage: between the workpiece and the tool's inclined (conical) bottom surface,
  from r = R_c, gap ``gap_inner`` h_i, to r = R_w, gap ``gap_outer`` h_o; the periphery
  r = R_w is the outlet;
* three inlet pipes of diameter D through the chamber's side wall, 120 degrees apart, each
  inclined by the ``injection_angle`` (25 degrees, Fig. 6c) to the workpiece plane and pointing
  down into the chamber; in plan each axis passes the device axis at the ``swirl_offset`` e, so
  that the three jets drive the swirl of Fig. 5b.  Inlet k (1, 2, 3) meets the chamber wall at
  azimuth ``rotation`` + 120 (k - 1) degrees, at height ``inlet_height`` z_w.

The seed states D (13, 20, 27 mm), the injection angle, 120 degrees, the inlet speed (22 m/s),
the radii and the 71,857 tetrahedra; the rest are choices, each a parameter:

* h_i = 10 mm, h_o = 4 mm: h r is the same at both ends (0.04 x 10 = 0.1 x 4 mm^2), so the mean
  radial speed entering and leaving the passage is equal (8.3 m/s for D = 20 mm at 22 m/s, 6.7
  m/s mid-way): the "decrease of flow passage scale" keeps the flow fast, as the seed requires,
  and a 100 um particle has 40 diameters of gap at the exit;
* H_c = 60 mm and z_w = 35 mm: the widest inlet (27 mm, an ellipse 30 mm tall on the wall) fits
  on the chamber's side wall between the passage roof (10 mm) and the ceiling with 10 mm to
  spare on either side;
* e = 20 mm (R_c / 2): the jets cross the chamber off-centre and hit the workpiece near the
  chamber's edge (a 25 degree jet from 35 mm height reaches the floor after 75 mm, about the
  chord length 69 mm), which gives the swirl and the central low-speed core of Fig. 5b;
* ``inlet_length`` 50 mm (2.5 D at D = 20 mm): enough pipe for the inlet face to lie clear of
  the tool, short enough to stay cheap; the inlet profile is imposed on its face anyway.

Sizes: ``level`` coarse (tests, a few thousand cells), medium, fine (about 72k tetrahedra, like
the seed's 71,857), and for the solvers' scaling benchmark finer and finest (the fine sizes
times 0.62 and 0.42: 269,277 tetrahedra, and about 1e6).  The inlet rims are resolved at every
level (40 segments per circle, so the inlet area is within 0.5 % of pi D^2 / 4), and the mesh
is refined near the inlets and the workpiece.

Physical groups: ``inlet_1``, ``inlet_2``, ``inlet_3``, ``outlet``, ``wall`` (tool and the
inlet pipes), ``workpiece`` and the volume ``fluid``.
"""

from __future__ import annotations

import math

import numpy as np

from .errors import MeshError

R_W = 0.1
R_C = 0.04

DEFAULTS = dict(inlet_diameter=0.02, rotation=0.0, injection_angle=25.0, swirl_offset=0.02,
                chamber_height=0.06, inlet_height=0.035, gap_inner=0.010, gap_outer=0.004,
                inlet_length=0.05, level="coarse")

ALGO3D = 10  # HXT: min radius ratio 0.2 where Delaunay (1) left 0.02 slivers
# far-field size, size over the workpiece and in the passage (m)
LEVELS = {"coarse": (0.018, 0.009), "medium": (0.0068, 0.0040), "fine": (0.0042, 0.0025),
          "finer": (0.0026, 0.00155), "finest": (0.00175, 0.00104)}


def check(p: dict) -> dict:
    """Validated parameters (defaults filled in); errors name the parameter and the range."""
    unknown = set(p) - set(DEFAULTS)
    if unknown:
        raise MeshError(f"fpp: unknown parameter(s) {sorted(unknown)}; known: {sorted(DEFAULTS)}")
    q = {**DEFAULTS, **p}
    if q["level"] not in LEVELS:
        raise MeshError(f"fpp: level = {q['level']!r}: one of {list(LEVELS)}")
    for k in DEFAULTS:
        if k != "level":
            try:
                q[k] = float(q[k])
            except (TypeError, ValueError):
                raise MeshError(f"fpp: {k} = {q[k]!r}: a number") from None
    D, Hc, zw = q["inlet_diameter"], q["chamber_height"], q["inlet_height"]
    half = 0.5 * D / math.cos(math.radians(q["injection_angle"]))  # half height on the wall
    rules = [
        ("inlet_diameter", 0.002 <= D <= 0.035, "in [0.002, 0.035] m"),
        ("injection_angle", 0.0 <= q["injection_angle"] <= 60.0, "in [0, 60] degrees"),
        ("swirl_offset", 0.0 <= q["swirl_offset"] <= R_C - 0.5 * D - 0.002,
         f"in [0, R_c - D/2 - 2 mm] = [0, {R_C - 0.5 * D - 0.002:.4g}] m"),
        ("gap_outer", 0.0005 <= q["gap_outer"] <= q["gap_inner"], "in [0.5 mm, gap_inner]"),
        ("gap_inner", q["gap_inner"] < Hc, "below chamber_height"),
        ("inlet_height", q["gap_inner"] + half + 0.001 <= zw <= Hc - half - 0.001,
         f"such that the inlet ({2 * half:.4g} m tall on the wall) fits between the passage "
         f"roof and the ceiling: [{q['gap_inner'] + half + 0.001:.4g}, {Hc - half - 0.001:.4g}] m"),
        ("inlet_length", q["inlet_length"] >= D, "at least the inlet diameter"),
    ]
    for k, ok, what in rules:
        if not ok:
            raise MeshError(f"fpp: {k} = {q[k]!r}: {what}")
    return q


def inlet_frames(p: dict):
    """For each inlet: the centre of its face, the unit axis pointing into the device, and the
    point where the axis meets the chamber wall."""
    a = math.radians(p["injection_angle"])
    beta = math.asin(p["swirl_offset"] / R_C)
    out = []
    for k in range(3):
        phi = math.radians(p["rotation"] + 120.0 * k)
        er = np.array([math.cos(phi), math.sin(phi), 0.0])
        et = np.array([-math.sin(phi), math.cos(phi), 0.0])
        t = -math.cos(beta) * er + math.sin(beta) * et  # in plan: into the chamber, off-centre
        d = math.cos(a) * t - math.sin(a) * np.array([0.0, 0.0, 1.0])
        wall = R_C * er + np.array([0.0, 0.0, p["inlet_height"]])
        out.append((wall - p["inlet_length"] * d, d, wall))
    return out


def sample_points(n: int = 14, spacing: float = 0.007, first: float = 0.0035, copies: int = 3):
    """The sample points of Fig. 15: circles of 2 mm diameter on the workpiece along a radius,
    at r = 3.5, 10.5, ... 94.5 mm (7 mm apart, so every circle lies on the workpiece and six of
    them in the non-constrained space r < 0.04 m), on the x axis and on its copies 120 degrees
    apart.  Returns an array (copies, n, 3) of centres (z = 0); the radius is 1 mm."""
    r = first + spacing * np.arange(n)
    out = np.zeros((copies, n, 3))
    for c in range(copies):
        th = 2 * math.pi * c / copies
        out[c, :, 0], out[c, :, 1] = r * math.cos(th), r * math.sin(th)
    return out


SAMPLE_RADIUS = 0.001


def build(gmsh, **params) -> None:
    """Create, tag and mesh the device in the current gmsh model."""
    p = check(params)
    occ = gmsh.model.occ
    D = p["inlet_diameter"]
    hi, ho, Hc = p["gap_inner"], p["gap_outer"], p["chamber_height"]
    parts = [(3, occ.addCylinder(0, 0, 0, 0, 0, Hc, R_C)),
             (3, occ.addCylinder(0, 0, 0, 0, 0, ho, R_W))]
    if hi > ho:
        parts.append((3, occ.addCone(0, 0, ho, 0, 0, hi - ho, R_W, R_C)))
    frames = inlet_frames(p)
    for c, d, _ in frames:
        L = p["inlet_length"] + 0.5 * D  # reaches into the chamber; the fuse trims it
        parts.append((3, occ.addCylinder(*c, *(L * d), 0.5 * D)))
    fluid, _ = occ.fuse(parts[:1], parts[1:])
    occ.synchronize()
    vols = [t for d, t in fluid if d == 3]
    if len(vols) != 1:
        raise MeshError(f"fpp: the parts fused into {len(vols)} volumes, expected 1")
    tol = 1e-6
    groups = {"inlet_1": [], "inlet_2": [], "inlet_3": [], "outlet": [], "workpiece": [],
              "wall": []}
    for _, s in gmsh.model.getBoundary([(3, vols[0])], oriented=False):
        x0, y0, z0, x1, y1, z1 = gmsh.model.getBoundingBox(2, s)
        com = np.array(occ.getCenterOfMass(2, s))
        inlet = [k for k, (c, _, _) in enumerate(frames) if np.linalg.norm(com - c) < 1e-6]
        if inlet:
            groups[f"inlet_{inlet[0] + 1}"].append(s)
        elif abs(z0) < tol and abs(z1) < tol:
            groups["workpiece"].append(s)
        elif z0 > -tol and z1 < ho + tol and max(x1, y1, -x0, -y0) > R_W - tol and z1 > tol:
            groups["outlet"].append(s)
        else:
            groups["wall"].append(s)
    for name, tags in groups.items():
        if not tags:
            raise MeshError(f"fpp: no surface found for {name!r}")
    for i, (name, tags) in enumerate(groups.items()):
        gmsh.model.addPhysicalGroup(2, tags, i + 1)
        gmsh.model.setPhysicalName(2, i + 1, name)
    gmsh.model.addPhysicalGroup(3, vols, 1)
    gmsh.model.setPhysicalName(3, 1, "fluid")
    _sizes(gmsh, p, groups)
    gmsh.model.mesh.generate(3)


def _sizes(gmsh, p: dict, groups: dict) -> None:
    from .benchmarks import _set_number

    h_far, h_wp = LEVELS[p["level"]]
    D = p["inlet_diameter"]
    h_rim = math.pi * D / 40  # 40 segments per inlet circle: area within 0.5 %
    f = gmsh.model.mesh.field
    fields = []
    inlet_surfs = [s for k in (1, 2, 3) for s in groups[f"inlet_{k}"]]
    rims = [c for _, c in gmsh.model.getBoundary([(2, s) for s in inlet_surfs], oriented=False)]
    for what, ents, h0, h1, dist in (
            ("CurvesList", rims, h_rim, h_far, 2.0 * D),
            ("SurfacesList", inlet_surfs, min(h_far, D / 4), h_far, 2.0 * D),
            ("SurfacesList", groups["workpiece"], h_wp, h_far, 0.02)):
        dist_f = f.add("Distance")
        f.setNumbers(dist_f, what, ents)
        _set_number(f, dist_f, ("Sampling", "NumPointsPerCurve"), 100)
        thr = f.add("Threshold")
        _set_number(f, thr, ("InField", "IField"), dist_f)
        _set_number(f, thr, ("SizeMin", "LcMin"), h0)
        _set_number(f, thr, ("SizeMax", "LcMax"), h1)
        f.setNumber(thr, "DistMin", 0.0)
        f.setNumber(thr, "DistMax", dist)
        fields.append(thr)
    mn = f.add("Min")
    f.setNumbers(mn, "FieldsList", fields)
    f.setAsBackgroundMesh(mn)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)
    gmsh.option.setNumber("Mesh.Algorithm3D", ALGO3D)
    gmsh.option.setNumber("Mesh.Optimize", 1)
