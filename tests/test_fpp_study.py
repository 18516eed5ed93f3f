"""The reference study's chain (Ji et al. 2017): contact statistics on the workpiece, the report
of a device run, and the smoke fidelity of the device scene run end to end."""

import csv
import json
import math
import os
import shutil
import tomllib

import numpy as np
import pytest

from coupling.app import cli
from coupling.app.checkpoint import MANIFEST
from coupling.app.coupled_run import _outlet, _plane_or_cylinder
from coupling.app.scene import SceneError, load_scene
from coupling.study import contacts as pp
from coupling.study.sweep import (
    Case,
    _checkpoint_of,
    _finished,
    apply_changes,
    case_texts,
    dump_toml,
    load_sweep,
    realisation_text,
    run_dir,
)
from dem.io import save_records, write_vtk
from dem.particles import ParticleSet
from dem.walls import RECORD_COLUMNS
from fem_fluid import dolfinx_api as dx
from meshes import device
from meshes.generators import generate
from meshes.gmshfile import read_gmsh

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = os.path.join(ROOT, "scenes", "fpp_smoke.toml")


def disk_points(n, radius, seed=0):
    rng = np.random.default_rng(seed)
    r = radius * np.sqrt(rng.random(n))
    phi = 2 * np.pi * rng.random(n)
    return r * np.cos(phi), r * np.sin(phi)


def test_uniformity_is_the_poisson_floor_for_random_contacts_and_large_for_a_patch():
    """N contacts thrown uniformly over the disk: counts per equal-area cell are Poisson with
    mean N/60, so the CoV is sqrt(60/N) to within its own sampling error (a few %); all contacts
    in one cell give the largest CoV, sqrt(cells - 1)."""
    R = 0.1
    x, y = disk_points(60000, R)
    c = pp.sector_counts(x, y, R)
    assert c.shape == (5, 12) and c.sum() == 60000
    assert pp.uniformity(x, y, R) == pytest.approx(math.sqrt(60 / 60000), rel=0.15)
    xs, ys = np.full(100, 0.05), np.full(100, 0.001)
    assert pp.uniformity(xs, ys, R) == pytest.approx(math.sqrt(59), rel=1e-12)
    assert math.isnan(pp.uniformity(np.zeros(0), np.zeros(0), R))


def fake_records(x, y, impulse, vn, vt, t0=0.0):
    n = len(x)
    rec = {c: np.zeros(n) for c in RECORD_COLUMNS}
    rec.update(x=np.asarray(x, float), y=np.asarray(y, float), impulse=np.full(n, impulse),
               vn=np.full(n, vn), vt=np.full(n, vt), t=np.full(n, t0))
    return rec


def test_collision_pressure_is_the_summed_impulse_per_area_and_time():
    """40 impacts of 1e-8 N s each inside the first sample circle (r = 1 mm) over 0.01 s:
    p = 40e-8 / (pi 1e-6 x 0.01) = 12.73 Pa; speed sqrt(3² + 4²) = 5 m/s; R* = v p."""
    c = device.sample_points()
    x = c[0, 0, 0] + 0.0005 * np.cos(np.linspace(0, 6, 40))
    y = c[0, 0, 1] + 0.0005 * np.sin(np.linspace(0, 6, 40))
    rec = fake_records(x, y, 1e-8, 3.0, 4.0)
    st = pp.sample_point_stats(rec, c, device.SAMPLE_RADIUS, 0.01)
    p = 40e-8 / (math.pi * 1e-6 * 0.01)
    assert st["count"].shape == (3, 14) and st["count"][0, 0] == 40 and st["count"].sum() == 40
    assert st["pressure"][0, 0] == pytest.approx(p, rel=1e-12)
    assert st["speed"][0, 0] == pytest.approx(5.0) and st["vn"][0, 0] == pytest.approx(3.0)
    assert st["removal"][0, 0] == pytest.approx(5.0 * p)
    assert np.all(st["pressure"].ravel()[1:] == 0) and np.isnan(st["speed"][1, 0])
    rings = pp.ring_stats(rec, c[0, :, 0], 0.002, 0.01)
    ring_area = math.pi * (0.0045**2 - 0.0025**2)
    assert rings["count"][0] == 40
    assert rings["pressure"][0] == pytest.approx(40e-8 / (ring_area * 0.01))


def test_radial_texture_is_one_for_radial_tracks_zero_for_rings_and_two_over_pi_at_random():
    rng = np.random.default_rng(3)
    n, k = 400, 6  # particles, contacts each
    phi = rng.uniform(0, 2 * np.pi, n)
    gid = np.repeat(np.arange(n), k)
    t = np.tile(np.arange(k) * 1e-4, n)
    r = 0.02 + np.tile(np.arange(k) * 0.005, n)
    radial = fake_records(r * np.cos(np.repeat(phi, k)), r * np.sin(np.repeat(phi, k)), 0, 0, 0)
    radial.update(gid=gid, t=t)
    assert pp.radial_alignment(radial) == (pytest.approx(1.0, abs=1e-12), n * (k - 1))
    ang = np.repeat(phi, k) + np.tile(np.arange(k) * 0.05, n)  # arcs at r = 50 mm
    ring = fake_records(0.05 * np.cos(ang), 0.05 * np.sin(ang), 0, 0, 0)
    ring.update(gid=gid, t=t)
    assert pp.radial_alignment(ring)[0] < 0.03  # chords of 0.05 rad: |cos| = sin(0.025)
    x0, y0 = rng.uniform(-0.05, 0.05, (2, n))
    theta = rng.uniform(0, 2 * np.pi, (n, k))
    xs = x0[:, None] + np.cumsum(0.003 * np.cos(theta), axis=1)
    ys = y0[:, None] + np.cumsum(0.003 * np.sin(theta), axis=1)
    rand = fake_records(xs.ravel(), ys.ravel(), 0, 0, 0)
    rand.update(gid=gid, t=t)
    assert pp.radial_alignment(rand)[0] == pytest.approx(2 / np.pi, abs=0.03)  # 2000 steps
    assert math.isnan(pp.radial_alignment(fake_records([0.01], [0.0], 0, 0, 0))[0])


def test_device_outlet_is_fitted_as_the_rim_cylinder_and_inlets_as_planes():
    """The outlet ring r = R_w of the device: axis z, radius 0.1 m to round-off; an inlet is a
    plane with its normal into the pipe (the inlet axis); the tool's wall is neither."""
    p, path, _ = generate("fpp", {"level": "coarse"})
    tri = read_gmsh(path)
    centre = np.concatenate([v for v, _ in tri.values()]).mean(axis=0)
    pt, axis, radius = _plane_or_cylinder("outlet", *tri["outlet"], centre)
    assert radius == pytest.approx(device.R_W, rel=1e-12)
    assert abs(abs(axis[2]) - 1) < 1e-12 and np.hypot(pt[0], pt[1]) < 1e-12
    _, d, _ = device.inlet_frames(p)[0]
    q, n = _plane_or_cylinder("inlet_1", *tri["inlet_1"], centre)
    assert n @ d == pytest.approx(1.0, abs=1e-9)
    with pytest.raises(SceneError, match="plane or a cylindrical"):
        _plane_or_cylinder("particles.outlets = 'wall'", *tri["wall"], centre)
    # the DEM removes particles on the facets' innermost plane, inside the vertices' circle, so
    # a particle is gone before its centre leaves the mesh (no steps without fluid forces)
    V, F = tri["outlet"]
    r_in = _outlet("outlet", V, F, centre)[2]
    centroid_r = np.hypot(*V[F].mean(axis=1)[:, :2].T)
    assert 0.99 * device.R_W < r_in < device.R_W and np.all(centroid_r >= r_in - 1e-12)


def fake_run(d, scene_text, contacts: int, seed=0, out_rate=2e4, q_out=0.0069 * 3 * (1 - 1e-3),
             columns=None, patch=0):
    """A run directory as a coupled FPP run leaves it: 10 ms of particles after 15 ms of
    spin-up, random workpiece contacts (with ``columns`` set as given) and ``patch`` more at
    one point (r = 10 mm), ``out_rate`` particles/s leaving from t = 20 ms."""
    os.makedirs(os.path.join(d, "particles"))
    with open(os.path.join(d, "scene.toml"), "w") as f:
        f.write(scene_text)
    with open(os.path.join(d, "summary.json"), "w") as f:
        json.dump({"end_time": 0.025, "status": "finished"}, f)
    q = 0.0069
    with open(os.path.join(d, "history.csv"), "w") as f:
        w = csv.writer(f)
        w.writerow(["t", "U0", "U1", "U2", "Q_inlet_1", "Q_inlet_2", "Q_inlet_3", "Q_outlet",
                    "Q_net", "removed"])
        for tk in np.linspace(0.0, 0.025, 26):
            w.writerow([tk, 5.0, 1.0, 4.0, -q, -q, -q, q_out, q_out - 3 * q,
                        round(out_rate * max(tk - 0.02, 0))])
    x, y = disk_points(contacts, device.R_W, seed=seed)
    x, y = np.r_[x, np.full(patch, 0.01)], np.r_[y, np.zeros(patch)]
    rec = fake_records(x, y, 1e-9, 1.0, 1.0, t0=0.02)
    rec.update({k: np.full(len(x), v, dtype=float) for k, v in (columns or {}).items()})
    save_records(os.path.join(d, "impacts.npz"), rec, ["workpiece", "wall"])
    ps = ParticleSet()
    ps.add([[0.01, 0.0, 0.01], [0.05, 0.02, 0.003]], radius=5e-5, density=3200,
           v=[[1, 0, 0], [0, 3, 0]])
    write_vtk(os.path.join(d, "particles", "particles_00000.vtk"), ps)
    return str(d)


def test_report_of_a_run_writes_figures_and_the_numbers(tmp_path):
    text = open(SMOKE).read()
    run = fake_run(tmp_path / "a", text, 3000)
    other = fake_run(tmp_path / "b", text.replace("rotation = 0.0", "rotation = 60.0"), 3000,
                     seed=1)
    assert cli.main(["report", run, "--overlay", other]) == 0
    out = os.path.join(run, "report")
    for f in ("monitor.png", "contacts.png", "collisions.png", "particles.png", "report.md"):
        assert os.path.getsize(os.path.join(out, f)) > 1000
    res = json.load(open(os.path.join(out, "report.json")))
    assert res["workpiece_contacts"] == 3000
    assert res["flow_balance_rel"]["last"] == pytest.approx(1e-3)
    q_out = 0.0069 * 3 * (1 - 1e-3)
    assert res["outlet_mean_velocity_m_s"] == pytest.approx(q_out / (2 * math.pi * 0.1 * 0.004))
    assert res["particles_out_per_s"] == pytest.approx(2e4, rel=0.05)
    # random contacts sit on their Poisson floor; doubling them lowers it by sqrt(2)
    assert res["uniformity_cov"] == pytest.approx(res["uniformity_poisson_floor"], rel=0.3)
    assert res["uniformity_poisson_floor_overlaid"] == pytest.approx(
        res["uniformity_poisson_floor"] / math.sqrt(2))
    assert "| contacts on the workpiece | 3000 |" in open(os.path.join(out, "report.md")).read()


def _without_erosion(text: str) -> str:
    """A scene's text without its ``[erosion]`` section (the last one of the device scenes)."""
    return text.split("\n[erosion]")[0] + "\n"


EROSION = """
[erosion]
models = ["oka", "archard", "dnv", "finnie"]
oka = { hardness = 1.8 }
archard = { k = 1e-4, hardness = 1.8e9 }
"""


def test_the_report_maps_the_material_removal_of_each_erosion_model(tmp_path):
    """Random contacts (3000 per run), each the same impact (1 m/s at 45°, a 100 µm particle of
    1.7e-9 kg, 1e-6 N m of wear work): each model's volume rate is 3000 x its volume per contact
    over the 10 ms window, the mean depth rate that over the workpiece's area, the cells' CoV is
    the contact map's (equal weights), and the 60°-rotated overlay lowers it by about sqrt(2)."""
    from coupling.study import erosion as er

    text = _without_erosion(open(SMOKE).read()) + EROSION
    cols = {"mass": 1.7e-9, "radius": 5e-5, "wear_work": 1e-6}
    run = fake_run(tmp_path / "a", text, 3000, columns=cols)
    other = fake_run(tmp_path / "b", text.replace("rotation = 0.0", "rotation = 60.0"), 3000,
                     seed=1, columns=cols)
    assert cli.main(["report", run, "--overlay", other]) == 0
    out = os.path.join(run, "report")
    assert os.path.getsize(os.path.join(out, "removal.png")) > 1000
    res = json.load(open(os.path.join(out, "report.json")))
    one = {k: np.array([v]) for k, v in dict(cols, vn=1.0, vt=1.0).items()}
    area = math.pi * device.R_W**2
    for name, model in er.build_models(tomllib.loads(EROSION)["erosion"]).items():
        d = res["removal"][name]
        v = float(model.volume(one)[0])
        assert v > 0
        assert d["volume_rate_mm3_s"] == pytest.approx(3000 * v / 0.01 * 1e9, rel=1e-9)
        assert d["mean_depth_um_h"] == pytest.approx(3000 * v / (area * 0.01) * 3.6e9, rel=1e-9)
        assert d["uniformity_cov"] == pytest.approx(res["uniformity_cov"], rel=1e-9)
        assert d["uniformity_cov_overlaid"] == pytest.approx(d["uniformity_cov"] / math.sqrt(2),
                                                             rel=0.3)
    assert "| oka |" in open(os.path.join(out, "report.md")).read()
    # the ParaView maps: every cell's area x its depth rate sums to the volume rate, the
    # contacts to the 3000, at both resolutions
    for f, cells in (("removal.vtk", 60), ("removal_fine.vtk", 20 * 72)):
        pts, polys, data = read_cells_vtk(os.path.join(out, f))
        assert len(polys) == cells and data["contacts"].sum() == 3000
        area = np.array([shoelace(pts[p]) for p in polys])
        for name, d in res["removal"].items():
            got = (area * data[f"{name}_um_h"]).sum() / 3.6e9 * 1e9  # µm/h m² -> mm³/s
            # the polygons' chords cut each arc: their areas are within 1 % of the sectors'
            assert got == pytest.approx(d["volume_rate_mm3_s"], rel=0.01), (f, name)


def shoelace(xy) -> float:
    x, y = xy[:, 0], xy[:, 1]
    return 0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def read_cells_vtk(path):
    """(points, polygons, cell data) of a legacy-VTK polydata file as the report writes it."""
    lines = open(path).read().split("\n")
    i = next(k for k, t in enumerate(lines) if t.startswith("POINTS"))
    n = int(lines[i].split()[1])
    pts = np.array([[float(v) for v in t.split()] for t in lines[i + 1:i + 1 + n]])
    i += 1 + n
    m = int(lines[i].split()[1])
    polys = [np.array(t.split()[1:], int) for t in lines[i + 1:i + 1 + m]]
    i += 1 + m
    assert lines[i] == f"CELL_DATA {m}"
    data, i = {}, i + 1
    while i < len(lines) and lines[i].startswith("SCALARS"):
        data[lines[i].split()[1]] = np.array([float(v) for v in lines[i + 2:i + 2 + m]])
        i += 2 + m
    return pts, polys, data


def test_an_erosion_section_is_checked_at_load(tmp_path):
    text = _without_erosion(open(SMOKE).read())
    p = tmp_path / "s.toml"
    p.write_text(text + EROSION.replace("hardness = 1.8 }", "hardness = -1 }"))
    with pytest.raises(SceneError, match=r"erosion.oka.hardness = -1.0"):
        load_scene(str(p))
    p.write_text(text + EROSION)
    assert sorted(load_scene(str(p)).erosion) == ["archard", "dnv", "finnie", "oka"]


def viscosity_sweep(tmp_path, header: str = ""):
    """A sweep file of three viscosities over the smoke scene: (its path, cases, their texts)."""
    shutil.copy(SMOKE, tmp_path / "base.toml")
    sw = tmp_path / "sw.toml"
    sw.write_text('[sweep]\nname = "t3"\nbase = "base.toml"\n' + header + "".join(
        f'[[case]]\nname = "mu{k}"\nset = {{ "fluid.viscosity" = {m} }}\n'
        for k, m in enumerate((0.005, 0.03, 0.06))))
    name, base, cases = load_sweep(str(sw))
    return sw, cases, case_texts(name, base, cases)


def test_sweep_skips_finished_cases_and_judges_the_conclusions(tmp_path):
    """Three finished viscosity cases (their scene copies equal the sweep's texts, so nothing
    runs): more particles out and a slower outlet at higher viscosity are the seed's trends and
    must be judged reproduced; the central core (axis speed 1/4 of that at r = 20 mm) too."""
    sw, cases, texts = viscosity_sweep(tmp_path)
    out = tmp_path / "out"
    for k, c in enumerate(cases):
        fake_run(out / c.name, texts[c.name], 2000, seed=k, out_rate=1e4 * (k + 1),
                 q_out=0.0207 * (1 - 0.1 * k))
    assert cli.main(["sweep", str(sw), "-o", str(out), "-n", "1"]) == 0
    rep = json.load(open(out / "report.json"))
    verdict = {a: v for a, _, v in rep["conclusions"]}
    assert verdict["higher viscosity carries more particles out of the passage"] == "reproduced"
    assert verdict["the outlet fluid velocity falls with viscosity"] == "reproduced"
    assert verdict["a low-velocity core at the centre (Rankine vortex core)"] == "reproduced"
    assert (out / "outlet_by_viscosity.png").stat().st_size > 1000
    assert "mu1" in (out / "report.md").read_text()


WEAR = {"mass": 1.7e-9, "radius": 5e-5, "wear_work": 1e-9}  # a 100 µm particle's record


def test_sweep_judges_uniform_processing_by_the_removal_maps(tmp_path):
    """The seed's two conclusions on uniform processing, by each erosion model's map: three
    viscosities whose removal piles up more at one spot as mu grows (the ring profile's CoV
    rising with mu: reproduced), and two inlet diameters with their rotated cases overlaid,
    D = 13 mm patchy and D = 20 mm even (most uniform at 20 mm: reproduced); the maps and the
    removal table are in the report."""
    sw, cases, texts = viscosity_sweep(tmp_path)
    out = tmp_path / "t3"
    for k, c in enumerate(cases):
        fake_run(out / c.name, texts[c.name], 3000, seed=k, columns=WEAR, patch=300 * (k + 1))
    assert cli.main(["sweep", str(sw), "-o", str(out), "-n", "1"]) == 0
    rep = json.load(open(out / "report.json"))
    verdict = {a: v for a, _, v in rep["conclusions"]}
    for m in ("oka", "archard", "finnie", "dnv"):
        spread = [rep["cases"][c.name]["removal"][m]["ring_cov"] for c in cases]
        assert spread == sorted(spread), m
        assert verdict[f"low viscosity gives more uniform removal, by the {m} removal map "
                       "(the CoV of its ring profile grows with mu)"] == "reproduced"
    for f in ("maps_by_case.png", "removal_by_case.png"):
        assert (out / f).stat().st_size > 1000
    assert "## Material removal on the workpiece" in (out / "report.md").read_text()

    sw.write_text('[sweep]\nname = "t2"\nbase = "base.toml"\n' + "".join(
        f'[[case]]\nname = "D{d}"\nset = {{ "mesh.params.inlet_diameter" = {d / 1e3} }}\n'
        f'[[case]]\nname = "D{d}_rot60"\nset = {{ "mesh.params.inlet_diameter" = {d / 1e3}, '
        f'"mesh.params.rotation" = 60.0 }}\noverlay = "D{d}"\n' for d in (13, 20)))
    name, base, cases = load_sweep(str(sw))
    texts = case_texts(name, base, cases)
    out = tmp_path / "t2"
    for k, c in enumerate(cases):
        fake_run(out / c.name, texts[c.name], 3000, seed=k, columns=WEAR,
                 patch=1000 if c.name.startswith("D13") else 0)
    assert cli.main(["sweep", str(sw), "-o", str(out), "-n", "1"]) == 0
    rep = json.load(open(out / "report.json"))
    verdict = {a: v for a, _, v in rep["conclusions"]}
    for m in ("oka", "archard", "finnie", "dnv"):
        assert verdict[f"with the 60 degree rotation overlaid the removal is most uniform at D "
                       f"= 20 mm, by the {m} removal map"] == "reproduced"


def test_realisations_differ_in_their_seeds_alone(tmp_path):
    text = open(SMOKE).read()
    assert realisation_text(text, 1) == text
    a, b = tomllib.loads(text), tomllib.loads(realisation_text(text, 3))
    assert [i["seed"] for i in b["particles"]["insert"]] == [2001, 2002, 2003]
    assert b["coupling"]["dispersion_seed"] == 2 and b["scene"]["name"] == "fpp_smoke_r3"
    p = tmp_path / "r3.toml"
    p.write_text(realisation_text(text, 3))
    assert load_scene(str(p)).scene.name == "fpp_smoke_r3"  # a scene as any other
    for d in (a, b):
        d["particles"]["insert"] = [{k: v for k, v in i.items() if k != "seed"}
                                    for i in d["particles"]["insert"]]
        d["coupling"].pop("dispersion_seed", None)
        d["scene"].pop("name")
    assert a == b


def test_sweep_of_realisations_judges_with_intervals(tmp_path):
    """Three viscosities, three realisations each (fake runs with their own contacts): a trend
    ten times its scatter (particles out rising with mu, the outlet velocity falling) is
    reproduced with an interval; the report gives each case's mean ± its t half-width, the
    conclusions' statistics and their figure."""
    sw, cases, texts = viscosity_sweep(tmp_path, "realisations = 3\n")
    out = tmp_path / "t3"
    rng = np.random.default_rng(0)
    for k, c in enumerate(cases):
        for j in range(1, 4):
            fake_run(run_dir(str(out), c.name, j), realisation_text(texts[c.name], j), 2000,
                     seed=10 * k + j, out_rate=1e4 * (k + 1) * (1 + 0.05 * rng.standard_normal()),
                     q_out=0.0207 * (1 - 0.1 * k) * (1 + 0.002 * rng.standard_normal()))
    assert cli.main(["sweep", str(sw), "-o", str(out)]) == 0  # the file's 3: nothing runs
    rep = json.load(open(out / "report.json"))
    assert rep["realisations"] == 3 and len(rep["runs"]["mu1"]) == 3
    verdict = {a: v for a, _, v in rep["conclusions"]}
    stats = {d["seed"]: d for d in rep["conclusion_statistics"]}
    for seed in ("higher viscosity carries more particles out of the passage",
                 "the outlet fluid velocity falls with viscosity"):
        assert verdict[seed] == "reproduced", seed
        assert stats[seed]["n"] == 3 and stats[seed]["low"] <= stats[seed]["estimate"]
    assert stats["higher viscosity carries more particles out of the passage"]["low"] > 0
    md = (out / "report.md").read_text()
    assert "Each case ran 3 times" in md and " ± " in md
    assert (out / "conclusions_by_case.png").stat().st_size > 1000


def test_a_case_may_take_its_own_base_scene():
    """The fidelity sweep: its smoke and paper cases are those scenes, the default case the
    sweep's base, each named after its case."""
    name, base, cases = load_sweep(os.path.join(ROOT, "scenes", "fpp_fidelity.toml"))
    texts = case_texts(name, base, cases)
    for case, scene in (("smoke", "fpp_smoke"), ("default", "fpp_default"),
                        ("paper", "fpp_paper")):
        got = tomllib.loads(texts[case])
        want = tomllib.load(open(os.path.join(ROOT, "scenes", scene + ".toml"), "rb"))
        assert got["scene"].pop("name") == f"fpp_fidelity_{case}"
        want["scene"].pop("name")
        assert got == want, case


def test_sweep_errors_name_the_key(tmp_path):
    shutil.copy(SMOKE, tmp_path / "base.toml")
    sw = tmp_path / "sw.toml"
    sw.write_text('[sweep]\nname = "t"\nbase = "base.toml"\n[[case]]\nname = "a"\n'
                  'set = { "fluid.viscosityy" = 1.0 }\n')
    name, base, cases = load_sweep(str(sw))
    with pytest.raises(SceneError, match="fluid.viscosityy"):
        case_texts(name, base, cases)
    sw.write_text('[sweep]\nname = "t"\nbase = "nope.toml"\n[[case]]\nname = "a"\n')
    with pytest.raises(SceneError, match="sweep.base"):
        load_sweep(str(sw))
    for bad, what in (("realisations = 0", r"sweep.realisations = 0: a whole number >= 1"),
                      ("realisations = 2.5", r"sweep.realisations = 2.5"),
                      ("realisation = 3", r"sweep.realisation: unknown key"),
                      ('set = "fluid.scheme"', r"sweep.set = 'fluid.scheme': a table")):
        sw.write_text(f'[sweep]\nname = "t"\nbase = "base.toml"\n{bad}\n[[case]]\nname = "a"\n')
        with pytest.raises(SceneError, match=what):
            load_sweep(str(sw))
    sw.write_text('[sweep]\nname = "t"\nbase = "base.toml"\n[[case]]\nname = "a"\n'
                  'scene = "nope.toml"\n')
    with pytest.raises(SceneError, match=r"case\[0\].scene = 'nope.toml': no such scene file"):
        load_sweep(str(sw))
    sw.write_text('[sweep]\nname = "t"\nbase = "base.toml"\n[[case]]\nname = "a"\n')
    assert cli.main(["sweep", str(sw), "-o", str(tmp_path / "o"), "-n", "0"]) == 2


def test_a_sweep_wide_set_changes_every_case_before_its_own(tmp_path):
    import tomllib

    shutil.copy(SMOKE, tmp_path / "base.toml")
    sw = tmp_path / "sw.toml"
    sw.write_text('[sweep]\nname = "t"\nbase = "base.toml"\n'
                  'set = { "fluid.scheme" = "bdf1-linearised", "fluid.viscosity" = 0.01 }\n'
                  '[[case]]\nname = "a"\n[[case]]\nname = "b"\n'
                  'set = { "fluid.viscosity" = 0.02 }\n')
    texts = case_texts(*load_sweep(str(sw)))
    got = {c: tomllib.loads(t)["fluid"] for c, t in texts.items()}
    assert [got[c]["scheme"] for c in "ab"] == ["bdf1-linearised"] * 2
    assert [got[c]["viscosity"] for c in "ab"] == [0.01, 0.02]


def test_sweep_sets_array_entries_and_takes_over_a_run_of_the_same_scene(tmp_path):
    """``particles.insert.*.rate`` sets every inserter's rate, ``.1.`` one of them; a bad index
    is named; a finished run whose scene differs only in its name counts as finished, an
    interrupted one does not."""
    import tomllib

    base = tomllib.load(open(SMOKE, "rb"))
    n = len(base["particles"]["insert"])
    d = apply_changes(base, {"particles.insert.*.rate": 7.0, "particles.insert.1.seed": 9}, "c")
    assert [i["rate"] for i in d["particles"]["insert"]] == [7.0] * n
    assert [i["seed"] for i in d["particles"]["insert"]][1] == 9
    assert d["particles"]["insert"][0]["seed"] == base["particles"]["insert"][0]["seed"]
    with pytest.raises(SceneError, match=rf"particles.insert.{n}.rate.*array of {n}"):
        apply_changes(base, {f"particles.insert.{n}.rate": 1.0}, "c")
    with pytest.raises(SceneError, match="particles.insert.0.ratee"):
        apply_changes(base, {"particles.insert.0.ratee": 1.0}, "c")
    with pytest.raises(SceneError, match="array entry"):
        apply_changes(base, {"particles.insert.0": 1.0}, "c")
    texts = case_texts("a", base, [Case("x", {"particles.insert.*.rate": 7.0})])
    other = case_texts("b", base, [Case("y", {"particles.insert.*.rate": 7.0})])["y"]
    changed = case_texts("b", base, [Case("y", {"particles.insert.*.rate": 8.0})])["y"]
    (tmp_path / "scene.toml").write_text(other)
    (tmp_path / "summary.json").write_text('{"status": "finished"}')
    assert _finished(str(tmp_path), texts["x"])
    # an interrupted (or diverged) run leaves a summary too: it is run again
    (tmp_path / "summary.json").write_text('{"status": "interrupted"}')
    assert not _finished(str(tmp_path), texts["x"])
    (tmp_path / "summary.json").write_text('{"status": "finished"}')
    (tmp_path / "scene.toml").write_text(changed)
    assert not _finished(str(tmp_path), texts["x"])
    # an interrupted run of the same scene continues from its last complete checkpoint
    (tmp_path / "scene.toml").write_text(other)
    assert _checkpoint_of(str(tmp_path), texts["x"]) is None  # none written yet
    (tmp_path / "checkpoint").mkdir()
    (tmp_path / "checkpoint" / MANIFEST).write_text("{}")
    assert _checkpoint_of(str(tmp_path), texts["x"]) == str(tmp_path / "checkpoint")
    (tmp_path / "scene.toml").write_text(changed)
    assert _checkpoint_of(str(tmp_path), texts["x"]) is None


def test_scene_dump_reads_back_equal():
    import tomllib

    d = tomllib.load(open(SMOKE, "rb"))
    assert tomllib.loads(dump_toml(d)) == d


def test_report_refuses_a_directory_that_is_not_a_device_run(tmp_path, capsys):
    assert cli.main(["report", str(tmp_path)]) == 2
    assert "lacks" in capsys.readouterr().err


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    comm = dx.MPI.COMM_WORLD
    base = comm.bcast(str(tmp_path_factory.mktemp("fpp")) if comm.rank == 0 else None, root=0)
    out = os.path.join(base, f"smoke{comm.size}")
    assert cli.main(["run", SMOKE, "-o", out]) == 0
    comm.barrier()
    return out


@pytest.mark.mpi
def test_smoke_device_run_conserves_and_records(smoke_run):
    """The coarse device with the seed's particles and forces, 10 ms after a 15 ms spin-up
    (on 2 ranks too, the particles handed from rank to rank as they cross the partition):
    every particle inserted is in the device or counted out, and none is ever outside the fluid
    mesh (the outlet removes them on its facets' innermost plane); the inflow is 3 x 22 m/s x the
    inlet areas (the inlets own their rims); the fluid-phase flux over all boundaries balances the
    particles' volume to the solver's tolerance, inlets against the outlet to the rim's leak
    through the pipe-wall chords (0.11 %); the exchange balances to round-off."""
    s = json.load(open(os.path.join(smoke_run, "summary.json")))
    assert s["inserted"] == pytest.approx(3 * 2e4 * 0.010, abs=3)
    assert s["particles"] + s["particles_removed"] == s["inserted"]
    assert s["particle_steps_outside_mesh"] == 0 and s["alpha_min_bound_hits"] == 0
    assert s["momentum_balance_rel_error"] < 1e-10
    if s["ranks"] > 1:
        assert s["handed_over_to_another_rank"] > 0
    _, path, _ = generate("fpp", {"level": "coarse"})
    a = sum(_area(*read_gmsh(path)[f"inlet_{k}"]) for k in (1, 2, 3))
    q_in = -(s["Q_inlet_1"] + s["Q_inlet_2"] + s["Q_inlet_3"])
    # the fluid-phase flux ∫ α_f u·n falls short of U A by the solids fraction of the inlet cells
    # (a few 100 µm particles, 5e-13 m³ each, in cells of about 1e-7 m³: 1e-6 at most here)
    assert q_in == pytest.approx(22.0 * a, rel=1e-5) and q_in <= 22.0 * a * (1 + 1e-12)
    # ∫ α_f u·n over all boundaries = -d/dt ∫ α_f: the volume of the particles inserted in the
    # last step (3 of them per step: 6e4/s x 5e-5 s) less those removed, per second
    h = np.genfromtxt(os.path.join(smoke_run, "history.csv"), delimiter=",", names=True)
    dn = h["particles"][-1] - h["particles"][-2]
    vp = 4 / 3 * np.pi * 50e-6**3
    assert abs(s["Q_net"] - vp * dn / (h["t"][-1] - h["t"][-2])) < 1e-7 * q_in
    assert abs(q_in - s["Q_outlet"]) < 2e-3 * q_in
    assert s["impacts"] > 0 and np.isfinite(s["v_max"]) and s["v_max"] < 60.0
    assert s["dispersion"] == "random-walk" and s["dispersion_eddies"] > s["inserted"]
    # the monitors from the first spin-up step (60 steps of 0.25 ms), without particles there
    spin = h["t"] < 0.015 + 1e-9
    assert spin.sum() == 60 and h["t"][0] == pytest.approx(2.5e-4)
    assert np.all(h["particles"][spin] == 0) and np.all(np.isfinite(h["U0"]))


def _area(V, F):
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1).sum()


def test_smoke_device_run_reports(smoke_run):
    assert cli.main(["report", smoke_run]) == 0
    res = json.load(open(os.path.join(smoke_run, "report", "report.json")))
    rec = pp.load_impacts(os.path.join(smoke_run, "impacts.npz"), "workpiece", 0.015)
    assert res["workpiece_contacts"] == len(rec["t"]) > 0  # the eddies bring them down
    assert 0.0 <= res["radial_alignment"] <= 1.0 and res["radial_alignment_steps"] > 0
    assert sum(res["rings"]["count"]) <= len(rec["t"])
    assert res["flow_balance_rel"]["max"] < 2e-3
    # with the fluid volume's change every step's balance closes to the solver's tolerance
    # (without it, it is the particles' volume entering: the inflow's solids fraction)
    assert res["flow_balance_with_storage_rel"] < 1e-7
