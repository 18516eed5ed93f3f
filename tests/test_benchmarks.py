"""Smoke test of the work-precision benchmark (its --quick mode): it runs and writes its CSVs."""

import csv
import importlib.util
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.mark.slow
def test_fluid_dfg_benchmark_quick_writes_its_tables(shared_tmp, comm):
    spec = importlib.util.spec_from_file_location("fluid_dfg", os.path.join(ROOT, "benchmarks",
                                                                            "fluid_dfg.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--quick", "--out", shared_tmp])
    comm.barrier()
    rows = list(csv.DictReader(open(os.path.join(shared_tmp, "fluid_dfg_quick.csv"))))
    assert list(rows[0]) == ["element", "level", "dofs", "ranks", "wall_s", "cD", "cL", "err_cD",
                             "err_cL"]
    assert {r["element"] for r in rows} == {"P1-P1", "P2-P1"} and len(rows) == 4
    p2 = [r for r in rows if r["element"] == "P2-P1"]
    assert float(p2[1]["err_cD"]) < float(p2[0]["err_cD"]) < 1e-3
    assert os.path.exists(os.path.join(shared_tmp, "fluid_dfg_quick.png"))
    assert os.path.exists(os.path.join(shared_tmp, "fluid_dfg_2d2_quick.csv"))
