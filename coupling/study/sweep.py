"""``vansdem sweep SWEEP.toml``: run the cases of one of the reference study's tables and build
one report that sets each of the seed's conclusions beside vansdem's numbers.

A sweep file names a base scene and its cases, each a set of changes to the base by dotted key::

    [sweep]
    name = "fpp_table3"
    base = "fpp_default.toml"          # relative to the sweep file
    set = { "fluid.scheme" = "bdf1-linearised" }   # optional: changes to every case, first
    [[case]]
    name = "mu_0.005"
    set = { "fluid.viscosity" = 0.005 }
    overlay = ""                        # a case whose contacts are overlaid (Table 2's 60 degrees)
    scene = ""                          # optional: the case's own base scene (another fidelity)

Each case runs ``realisations`` times (``[sweep] realisations = N`` or ``--realisations N``,
default 5): realisation k has the insertion seeds moved by 1000 (k - 1) and the dispersion seed
by k - 1, everything else equal, and runs into ``OUTPUT/<case>`` (k = 1) or
``OUTPUT/<case>.r<k>`` (``OUTPUT`` = ``results/<name>`` or ``-o``) with its own scene copy.  The
report (:mod:`coupling.study.sweep_report`) gives each case's mean with its confidence interval
and judges the seed's conclusions on them (:mod:`coupling.study.conclusions`).

The sweep is resumable: a run whose directory holds a ``summary.json`` for the same scene (its
name aside) is skipped; one with a checkpoint of the same scene continues from it.
``--jobs N`` runs N cases at a time, each as its own one-rank process (log in
``OUTPUT/<case>/run.log``, ``NUMBA_NUM_THREADS`` = cores / N unless set): the cases are
independent, so N single-rank runs use N cores better than one N-rank run, whose replicated
DEM does not scale.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import threading
import tomllib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

from ..app.scene import SceneError
from ..errors import CouplingError


@dataclass(frozen=True)
class Case:
    name: str
    changes: dict
    overlay: str = ""
    base: dict | None = None  # its own base scene (``scene = "FILE"``), else the sweep's


def _key(k: str) -> str:
    return k if re.fullmatch(r"[A-Za-z0-9_-]+", k) else '"' + k.replace('"', '\\"') + '"'


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise SceneError(f"sweep: cannot write {v!r} as TOML")


def dump_toml(data: dict) -> str:
    """TOML text of a scene dictionary (tables, arrays of tables, inline values)."""
    out: list[str] = []

    def table(d: dict, path: str) -> None:
        scalars = {k: v for k, v in d.items()
                   if not isinstance(v, dict) and not (isinstance(v, list) and v
                                                       and all(isinstance(x, dict) for x in v))}
        if path and (scalars or not d):
            out.append(f"\n[{path}]")
        for k, v in scalars.items():
            out.append(f"{_key(k)} = {_toml_value(v)}")
        for k, v in d.items():
            sub = f"{path}.{_key(k)}" if path else _key(k)
            if isinstance(v, dict):
                table(v, sub)
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for x in v:
                    out.append(f"\n[[{sub}]]")
                    for kk, vv in x.items():
                        out.append(f"{_key(kk)} = {_toml_value(vv)}")

    table(data, "")
    return "\n".join(out).lstrip("\n") + "\n"


def _put(node, parts: list, i: int, value, what: str) -> None:
    """Set ``parts[i:]`` under ``node`` to ``value`` (``what``: the key for errors)."""
    p, here = parts[i], ".".join(parts[:i + 1])
    if isinstance(node, list):
        if p == "*":
            targets = node
        elif p.isdigit() and int(p) < len(node):
            targets = [node[int(p)]]
        else:
            raise SceneError(f"{what}: {'.'.join(parts[:i]) or 'the scene'} is an array of "
                             f"{len(node)}; {p!r} is not an index below {len(node)} or '*'")
    elif isinstance(node, dict) and p in node:
        if i == len(parts) - 1:
            node[p] = value
            return
        targets = [node[p]]
    else:
        raise SceneError(f"{what}: the base scene has no {here}")
    if i == len(parts) - 1:
        raise SceneError(f"{what}: {here} is an array entry, not a key")
    for t in targets:
        _put(t, parts, i + 1, value, what)


def apply_changes(base: dict, changes: dict, where: str) -> dict:
    """A deep copy of ``base`` with each dotted key of ``changes`` set (the key must exist, so
    that a typo cannot silently add an unused setting).  In an array of tables a part is an index
    or ``*`` (every entry): ``"particles.insert.*.rate"``."""
    import copy

    d = copy.deepcopy(base)
    for key, value in changes.items():
        _put(d, key.split("."), 0, value, f"{where}.set.{key}")
    return d


def load_sweep(path: str, with_realisations: bool = False):
    """(name, base dictionary, cases) of a sweep file, and with ``with_realisations`` its
    ``[sweep] realisations`` (default REALISATIONS); errors name the key."""
    if not os.path.isfile(path):
        raise SceneError(f"sweep file {path!r}: no such file")
    with open(path, "rb") as f:
        try:
            data = tomllib.load(f)
        except tomllib.TOMLDecodeError as e:
            raise SceneError(f"{path}: not valid TOML: {e}") from None
    unknown = set(data) - {"sweep", "case"}
    if unknown:
        raise SceneError(f"{sorted(unknown)}: unknown section(s) of a sweep file; allowed: sweep, "
                         f"case")
    sw = data.get("sweep", {})
    for k in ("name", "base"):
        if not isinstance(sw.get(k), str) or not sw.get(k):
            raise SceneError(f"sweep.{k}: missing (a string)")
    extra = set(sw) - {"name", "base", "realisations", "set"}
    if extra:
        raise SceneError(f"sweep.{sorted(extra)[0]}: unknown key; allowed: name, base, "
                         "realisations, set")
    common = sw.get("set", {})
    if not isinstance(common, dict):
        raise SceneError(f"sweep.set = {common!r}: a table of dotted keys and values, e.g. "
                         "{ \"fluid.scheme\" = \"bdf1-linearised\" }")
    n_real = sw.get("realisations", REALISATIONS)
    if not isinstance(n_real, int) or isinstance(n_real, bool) or n_real < 1:
        raise SceneError(f"sweep.realisations = {n_real!r}: a whole number >= 1 (the runs of "
                         "each case, with their own insertion and dispersion seeds)")
    here = os.path.dirname(os.path.abspath(path))

    def scene_file(name: str, key: str) -> dict:
        p = os.path.join(here, name) if isinstance(name, str) else ""
        if not os.path.isfile(p):
            raise SceneError(f"{key} = {name!r}: no such scene file next to the sweep file")
        with open(p, "rb") as f:
            return tomllib.load(f)

    base = scene_file(sw["base"], "sweep.base")
    cases = []
    for i, c in enumerate(data.get("case", [])):
        where = f"case[{i}]"
        extra = set(c) - {"name", "set", "overlay", "scene"}
        if extra:
            raise SceneError(f"{where}.{sorted(extra)[0]}: unknown key; allowed: name, set, "
                             "overlay, scene")
        if not isinstance(c.get("name"), str) or not re.fullmatch(r"[A-Za-z0-9_-]+", c["name"]):
            raise SceneError(f"{where}.name = {c.get('name')!r}: letters, digits, '-' and '_' "
                             "(it names the case's directory and scene)")
        own = scene_file(c["scene"], f"{where}.scene") if "scene" in c else None
        cases.append(Case(c["name"], {**common, **c.get("set", {})}, c.get("overlay", ""), own))
    if not cases:
        raise SceneError("case: the sweep has no [[case]]")
    names = [c.name for c in cases]
    for c in cases:
        if c.overlay and c.overlay not in names:
            raise SceneError(f"case {c.name!r}: overlay = {c.overlay!r} is not a case; cases: "
                             f"{names}")
    return (sw["name"], base, cases) + ((n_real,) if with_realisations else ())


def case_texts(name: str, base: dict, cases) -> dict:
    """The scene text of each case: the base with the case's changes and its own name."""
    texts = {}
    for c in cases:
        scene = apply_changes(c.base if c.base is not None else base, c.changes,
                              f"case {c.name!r}")
        scene.setdefault("scene", {})["name"] = f"{name}_{c.name}"
        texts[c.name] = dump_toml(scene)
    return texts


def _same_scene(d: str, text: str) -> bool:
    """Whether ``d/scene.toml`` is the scene ``text`` but for its name (which does not change a
    run, so that a case may be taken over from another sweep's run of the same scene)."""
    def unnamed(t):
        data = tomllib.loads(t)
        data.get("scene", {}).pop("name", None)
        return data

    try:
        with open(os.path.join(d, "scene.toml")) as f:
            return unnamed(f.read()) == unnamed(text)
    except (OSError, tomllib.TOMLDecodeError):
        return False


def _finished(d: str, text: str) -> bool:
    """A run of this scene whose summary says it finished (an interrupted or diverged run
    writes its summary too, and is run again)."""
    if not _same_scene(d, text):
        return False
    try:
        with open(os.path.join(d, "summary.json")) as f:
            return json.load(f).get("status") == "finished"
    except (OSError, ValueError):
        return False


def run_in_processes(runs, jobs: int, log=print) -> None:
    """Run ``runs`` [(name, scene path, output dir, restart or None)] ``jobs`` at a time, each as
    ``python -m coupling run`` on one rank; raises a CouplingError naming every case that failed
    and the end of its log."""
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
    env.setdefault("NUMBA_NUM_THREADS", str(max(1, (os.cpu_count() or 1) // jobs)))
    env.setdefault("OMP_NUM_THREADS", "1")
    lock = threading.Lock()

    def say(msg):
        with lock:  # one whole line per message from the pool's threads
            log(msg)

    def one(run):
        name, spath, d, restart = run
        cmd = [sys.executable, "-m", "coupling", "run", spath, "-o", d]
        if restart:
            cmd += ["--restart", restart]
        say(f"[vansdem] sweep: case {name} started (log {os.path.join(d, 'run.log')})")
        with open(os.path.join(d, "run.log"), "w") as f:
            rc = subprocess.call(cmd, stdout=f, stderr=subprocess.STDOUT, env=env)
        say(f"[vansdem] sweep: case {name} " + ("finished" if rc == 0 else f"failed (exit {rc})"))
        return rc

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        codes = list(pool.map(one, runs))
    failed = [(r, c) for r, c in zip(runs, codes) if c != 0]
    if failed:
        tails = []
        for (name, _, d, _), rc in failed:
            with open(os.path.join(d, "run.log"), errors="replace") as f:
                tails.append(f"case {name} (exit {rc}):\n" + "".join(f.readlines()[-5:]))
        raise CouplingError("sweep: " + "\n".join(tails))


REALISATIONS = 5  # per case, unless the sweep file or --realisations says otherwise
SEED_STRIDE = 1000  # realisation k's insertion seeds: the scene's + SEED_STRIDE (k - 1)


def _checkpoint_of(d: str, text: str) -> str | None:
    """The checkpoint an interrupted run of this scene in ``d`` continues from, if it left one
    (its manifest names a complete set), else None."""
    from ..app.checkpoint import MANIFEST

    ck = os.path.join(d, "checkpoint")
    return ck if os.path.exists(os.path.join(ck, MANIFEST)) and _same_scene(d, text) else None


def realisation_text(text: str, k: int) -> str:
    """The scene of realisation ``k`` (1: the scene as written): every insertion's seed moved by
    SEED_STRIDE (k - 1) and the dispersion's by k - 1, everything else equal."""
    if k == 1:
        return text
    data = tomllib.loads(text)
    for ins in data.get("particles", {}).get("insert", []):
        ins["seed"] = int(ins.get("seed", 0)) + SEED_STRIDE * (k - 1)
    if "coupling" in data:
        data["coupling"]["dispersion_seed"] = (int(data["coupling"].get("dispersion_seed", 0))
                                               + k - 1)
    data.setdefault("scene", {})["name"] = f"{data['scene'].get('name', 'case')}_r{k}"
    return dump_toml(data)


def run_dir(out: str, case: str, k: int) -> str:
    """Realisation k of a case: ``OUTPUT/<case>`` for the first, ``OUTPUT/<case>.r<k>`` after
    (a case's name has no '.', so the two never meet)."""
    return os.path.join(out, case if k == 1 else f"{case}.r{k}")


def run_sweep(path: str, output: str | None = None, comm=None, log=print, jobs: int = 1,
              realisations: int | None = None) -> dict:
    """Run every unfinished realisation of every case (``jobs`` at a time as separate one-rank
    processes, see :func:`run_in_processes`), then the reports; returns {case: [each
    realisation's report numbers]}."""
    from fem_fluid import dolfinx_api as dx

    from ..app.run import run_scene
    from ..app.scene import load_scene
    from .report import report
    from .sweep_report import write_sweep_report

    comm = comm or dx.MPI.COMM_WORLD
    say = log if comm.rank == 0 else (lambda *a, **k: None)
    if jobs < 1 or (jobs > 1 and comm.size > 1):
        raise CouplingError(f"sweep --jobs = {jobs}: at least 1, and more than 1 only without "
                            "mpirun (each case then runs as its own one-rank process)")
    name, base, cases, n_real = load_sweep(path, with_realisations=True)
    n_real = realisations if realisations is not None else n_real
    if not isinstance(n_real, int) or isinstance(n_real, bool) or n_real < 1:
        raise CouplingError(f"sweep realisations = {n_real!r}: a whole number >= 1")
    out = output or os.path.join("results", name)
    texts = case_texts(name, base, cases)
    runs = [(c, k) for c in cases for k in range(1, n_real + 1)]
    pending = []
    for i, (c, k) in enumerate(runs, 1):
        d, text = run_dir(out, c.name, k), realisation_text(texts[c.name], k)
        label = f"{i}/{len(runs)} {c.name}" + (f" realisation {k}" if n_real > 1 else "")
        if _finished(d, text):
            say(f"[vansdem] sweep {name}: case {label}: finished before, skipped")
            continue
        restart = _checkpoint_of(d, text)
        spath = os.path.join(d, "case.toml")
        if comm.rank == 0:
            os.makedirs(d, exist_ok=True)
            with open(spath, "w") as f:
                f.write(text)
        comm.barrier()
        if jobs > 1:
            pending.append((label, spath, d, restart))
            continue
        say(f"[vansdem] sweep {name}: case {label}"
            + (f" (continuing from {restart})" if restart else ""))
        run_scene(load_scene(spath), output_dir=d, comm=comm, log=log, restart=restart)
    if pending:
        run_in_processes(pending, jobs, say)
    results = {}
    if comm.rank == 0:
        for c in cases:
            results[c.name] = [report(run_dir(out, c.name, k),
                                      run_dir(out, c.overlay, k) if c.overlay else None)
                               for k in range(1, n_real + 1)]
        write_sweep_report(name, out, cases, results,
                           {c.name: run_dir(out, c.name, 1) for c in cases})
    return comm.bcast(results, root=0)


def main_sweep(args) -> int:
    import sys

    from dem.errors import DEMError
    from fem_fluid import FluidError
    from meshes.errors import MeshError

    try:
        run_sweep(args.sweep, args.output, jobs=args.jobs, realisations=args.realisations)
    except (CouplingError, MeshError, DEMError) as e:
        print(f"vansdem: scene error: {e}", file=sys.stderr)
        return 2
    except FluidError as e:
        print(f"vansdem: fluid solver error: {e}", file=sys.stderr)
        return 3
    return 0
