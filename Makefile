# The two commands of the set-up contract: `make test` and `make demo`.
# Each creates .venv when needed and installs the project into it.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: test test-fast demo bench clean

# Each step says what it does first: the whole install takes a few minutes on a busy 2-core machine,
# and pip --quiet prints nothing while it works.
$(STAMP): pyproject.toml
	@echo "[install 1/4] $(VENV): a virtual environment"
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@echo "[install 2/4] lavlink and its test extra (numpy, scipy, numba, pymavlink, matplotlib, MAVSDK, Dask, ...)"
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test]'
	@echo "[install 3/4] MAVProxy 1.8, a test peer"
	# MAVProxy 1.8 as a test peer, without its GUI/3-D requirements (VTK, opencv-python)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps 'mavproxy>=1.8,<1.9'
	@echo "[install 4/4] bytecode and the planner's compiled kernels"
	# what a wheel install does once and an editable one leaves to every process: bytecode (the 1.8 MB
	# generated dialect: 12 ms instead of 230 per process) and the planner's compiled kernels (numba's
	# cache: 0.2 s instead of ~5 s for each test worker and each bridge's first replan)
	$(PY) -m compileall -q lavlink sim
	$(PY) -c "from lavlink.plan import warm_up; warm_up()"
	touch $(STAMP)
	@echo "[install] done: $(VENV)/bin/lavlink"

# The whole suite, in 6 worker processes (its e2e tests mostly wait on their peers, so 6 share 2
# cores well); plain `pytest` runs the same tests in one process. Bytecode is written even where the
# environment says not to: otherwise each worker compiles every module again (20 s of CPU).
test: $(STAMP)
	PYTHONDONTWRITEBYTECODE= $(PY) -m pytest -q -n 6

# The tests that need no socket, peer or child process: seconds, for the edit-test loop.
test-fast: $(STAMP)
	PYTHONDONTWRITEBYTECODE= $(PY) -m pytest -q -n 2 -m "not e2e and not slow and not cluster"

# the single vehicle through the paper's threats, then three vehicles crossing through one centre
demo: $(STAMP)
	$(VENV)/bin/lavlink demo --out demo-out
	$(VENV)/bin/lavlink demo --vehicles 3 --out demo-out

bench: $(STAMP)
	$(VENV)/bin/lavlink bench all --quick --out bench-out

clean:
	rm -rf $(VENV) demo-out bench-out .pytest_cache
