# vansdem: the commands the README names.  Everything runs with Debian's /usr/bin/python3, except
# test-latest, which runs the same suite in a venv with the current DOLFINx (0.11 wheel), and
# test-debian13, which runs `make test` in a Debian 13 root (DOLFINx 0.9) made by debootstrap.
PY      := /usr/bin/python3
MPIEXEC ?= mpirun
SCENE   ?= scenes/fpp_default.toml
TEST_WORKERS ?= auto
OUT     ?= results/$(basename $(notdir $(SCENE)))
export PYTHONPATH := $(CURDIR)
# OpenMPI refuses root without these (MPICH ignores them)
export OMPI_ALLOW_RUN_AS_ROOT := 1
export OMPI_ALLOW_RUN_AS_ROOT_CONFIRM := 1

.PHONY: setup install run test test-debian13 test-latest lint bench bench-quick clean

setup:
	@bash scripts/install-debian.sh

# the `vansdem` command: a venv seeing Debian's packages, linked into $(PREFIX)/bin
install: setup
	@bash scripts/install-vansdem.sh

# runs the scene into $(OUT); for an FPP device scene also writes its report ($(OUT)/report)
run: setup
	$(PY) -m coupling run $(SCENE) -o $(OUT)
	@if grep -q '^generator = "fpp"' $(SCENE); then $(PY) -m coupling report $(OUT); fi

# the serial tests on pytest-xdist's workers (one per core; they share the cores' numba threads,
# tests/conftest.py): the long ones (marked slow) first on their own, since xdist hands each
# worker a run of consecutive tests at the start and one worker held them all; then the MPI
# tests on 2 ranks
test: setup
	$(PY) -m pytest -q -n $(TEST_WORKERS) -m slow tests
	$(PY) -m pytest -q -n $(TEST_WORKERS) -m "not slow" tests
	$(MPIEXEC) -n 2 $(PY) -m pytest -q -m mpi tests

# the whole suite on Debian 13 (DOLFINx 0.9) from a Debian 12 machine, as root: the root is made
# once in $(DEBIAN13_ROOT) (default /var/cache/vansdem/debian13) and reused
test-debian13:
	@bash scripts/test-debian13.sh make test

test-latest: setup
	@venv=$$(bash scripts/venv-latest.sh | tail -n 1) && \
	  $$venv/bin/python -m pytest -q -n $(TEST_WORKERS) -m slow tests && \
	  $$venv/bin/python -m pytest -q -n $(TEST_WORKERS) -m "not slow" tests && \
	  $$venv/bin/mpirun -n 2 $$venv/bin/python -m pytest -q -m mpi tests

# ruff (rules and exceptions in pyproject.toml), pinned in the current-DOLFINx venv
lint:
	@venv=$$(bash scripts/venv-latest.sh | tail -n 1) && $$venv/bin/ruff check .

bench: setup
	$(PY) benchmarks/fluid_dfg.py
	$(PY) benchmarks/dem_peer.py
	$(PY) benchmarks/turbulence_channel.py
	$(PY) benchmarks/turbulence_bfs.py
	$(PY) benchmarks/coupled_cost.py
	$(PY) benchmarks/fluid_peer.py
	$(PY) benchmarks/fpp_paper_timing.py
	$(PY) benchmarks/erosion_models.py
	$(PY) benchmarks/fluid_schemes.py
	$(PY) benchmarks/fpp_schemes.py
	$(PY) benchmarks/parcel_removal.py
	$(PY) benchmarks/fluid_scaling.py

bench-quick: setup
	$(PY) benchmarks/fluid_dfg.py --quick
	$(PY) benchmarks/dem_peer.py --quick
	$(PY) benchmarks/turbulence_channel.py --quick
	$(PY) benchmarks/turbulence_bfs.py --quick
	$(PY) benchmarks/fluid_peer.py --quick --out results/bench-quick
	$(PY) benchmarks/fluid_scaling.py --quick

clean:
	rm -rf results .venv-latest
