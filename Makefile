# rths: two commands on a fresh machine.
#   make run    set up if needed, then run the main job (characterise, identify, design, El Centro RTHS)
#   make test   set up if needed, then run the whole test suite
#   make test-fast  the tests that start no ROS 2 node and are not marked slow
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.rths-installed
PACKAGES := rths_msgs_py rths_compensator rths_actuator_sim rths_substructure
PKG_FILES := $(foreach p,$(PACKAGES),src/$(p)/setup.py src/$(p)/setup.cfg src/$(p)/package.xml)
UV := uv==0.13.8
RUN_OUT ?= runs/main-$(shell date +%Y%m%d-%H%M%S)

.PHONY: setup bytecode run test test-fast bench lint constraints clean

setup: $(STAMP)

$(STAMP): requirements.txt constraints.txt $(PKG_FILES)
	# OpenSeesPy links the system's BLAS and LAPACK: installed here when missing (as root), or
	# the one command to run is printed.
	@if ! ldconfig -p | grep -q 'libblas.so.3 ' || ! ldconfig -p | grep -q 'liblapack.so.3 '; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo 'installing the system BLAS and LAPACK for OpenSeesPy (apt-get install libblas3 liblapack3)'; \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -q libblas3 liblapack3 >/dev/null \
	      || { apt-get update -q >/dev/null && DEBIAN_FRONTEND=noninteractive apt-get install -y -q libblas3 liblapack3 >/dev/null; }; \
	  else \
	    echo 'OpenSeesPy needs the system BLAS and LAPACK: run  sudo apt-get install libblas3 liblapack3'; exit 1; \
	  fi; \
	fi
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	# The dependencies through uv (pinned in constraints.txt): the same packages as pip's, in a
	# tenth of its time. Our own four packages through pip (setuptools' develop mode), which puts
	# their executables in lib/<pkg>, where `ros2 run` looks.
	$(BIN)/python -m pip install --quiet --disable-pip-version-check $(UV)
	$(BIN)/uv pip install --quiet --python $(BIN)/python --compile-bytecode \
		-c constraints.txt -r requirements.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps \
		--no-build-isolation $(foreach p,$(PACKAGES),-e src/$(p))
	# ament_python installs executables in lib/<pkg> (where `ros2 run` looks); put the
	# rths tool on the venv's PATH as well.
	ln -sf ../lib/rths_substructure/rths $(BIN)/rths
	touch $(STAMP)

# Our sources' bytecode, written ahead: every node process of a run imports them, and where
# PYTHONDONTWRITEBYTECODE is set (as on these machines) each would compile them again (half a
# second of a CPU per process). Only what changed since is compiled.
bytecode: setup
	@$(BIN)/python -m compileall -q -j 0 src >/dev/null

run: setup bytecode
	$(BIN)/rths main --out $(RUN_OUT)

# Tests run in pytest-xdist workers, half as many again as the cores: a test that starts nodes
# spends part of its time waiting (discovery, a stop's grace), which the third worker fills
# (docs/performance.md). The tests that share a module-scoped fixture (one graph run read by
# several tests) stay on one worker (tests/conftest.py).
# One BLAS (and Rust solver) thread per test process, and no identification worker processes
# (RTHS_WORKERS=1): the workers already fill the cores, and a pool in each of them only takes
# turns with the others'.
PYTEST_WORKERS := $(shell n=$$(nproc); echo $$(( n + (n + 1) / 2 )))
PYTEST_PARALLEL ?= -n $(PYTEST_WORKERS) --dist loadgroup
# PYTHONDONTWRITEBYTECODE empty: Python's default, so that pytest keeps its rewritten test
# modules and a source edited since `make bytecode` is compiled once, not in every process.
PYTEST_ENV := OPENBLAS_NUM_THREADS=1 RAYON_NUM_THREADS=1 RTHS_WORKERS=1 PYTHONDONTWRITEBYTECODE=

test: setup bytecode
	$(PYTEST_ENV) $(BIN)/python -m pytest $(PYTEST_PARALLEL)

test-fast: setup bytecode
	$(PYTEST_ENV) $(BIN)/python -m pytest $(PYTEST_PARALLEL) -m "not ros and not slow"

bench: setup bytecode
	$(BIN)/rths bench

# Style, the import contracts (import-linter, [tool.importlinter] in pyproject.toml) and the
# types (mypy, [tool.mypy]).
lint: setup
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests
	$(BIN)/lint-imports --no-cache
	$(BIN)/mypy

# Re-pin every dependency from requirements.txt in a scratch venv.
constraints:
	rm -rf /tmp/rths-pin && $(PYTHON) -m venv /tmp/rths-pin
	/tmp/rths-pin/bin/pip install --quiet -r requirements.txt
	{ echo '# Pinned versions of every package in the rths venv (direct ones in requirements.txt).'; \
	  echo '# Regenerate: make constraints.'; \
	  /tmp/rths-pin/bin/pip freeze --all | grep -v '^pip=='; } > constraints.txt

clean:
	rm -rf $(VENV) runs build install log
