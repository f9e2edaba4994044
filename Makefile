# QuietPaw: `make demo` and `make test` do everything on a fresh machine.
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
STAMP  := $(VENV)/.installed

# Offline machines keep the Go2 model beside the project; point mujoco-menagerie at it
# only when that folder exists (elsewhere the package downloads the model itself).
SHARED_MENAGERIE := $(abspath ../shared/menagerie)
ifneq ($(wildcard $(SHARED_MENAGERIE)/unitree_go2),)
export MENAGERIE_ROOT ?= $(SHARED_MENAGERIE)
endif
# Two physics threads and two torch threads on a 2-core machine unless told otherwise.
export OMP_NUM_THREADS ?= 2

.PHONY: install test test-fast lint demo bench results gl-deps clean

$(STAMP): pyproject.toml
	test -x $(PY) || python3 -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	# CPU build of torch first: a bare `torch` requirement would pull a multi-GB CUDA build.
	$(PIP) install -q torch==2.13.0
	$(PIP) install -q -e ".[test]"
	touch $(STAMP)

install: $(STAMP)

# Every test; test-fast leaves out the tier marked slow (training, long rollouts, a browser, DDS).
# make test shares the tests out to TEST_WORKERS pytest-xdist processes (tests/conftest.py says which stay
# together); test-fast runs in one: each worker first spends ~9 s of a core collecting, more than its ~20 s
# of tests would gain on 2 cores.
TEST_WORKERS ?= 3

test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadgroup

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

# Lint and type-check (settings in pyproject.toml).
lint: $(STAMP)
	$(VENV)/bin/ruff check quietpaw tests benchmarks
	$(VENV)/bin/mypy

# Offscreen rendering for the demo video: MuJoCo's EGL backend needs the system EGL library
# and Mesa drivers (Debian/Ubuntu: `sudo make gl-deps`). Without them `make demo` still
# writes the table and plots and says why there is no video.
gl-deps:
	apt-get install -y --no-install-recommends libegl1 libgl1-mesa-dri

# The trained-policy demo into demo-output/: table, Pareto and epsilon plots, video.
demo: $(STAMP)
	$(VENV)/bin/quietpaw demo --policy policies/cncp-flat --out demo-output

bench: $(STAMP)
	$(VENV)/bin/quietpaw bench env --num-envs 1024 --steps 200

# Every table and figure of docs/results/ from the evaluations saved there (about 20 s; docs/results/README.md).
results: $(STAMP)
	$(PY) benchmarks/results.py

clean:
	rm -rf $(VENV) demo-output .pytest_cache
