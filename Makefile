# The two commands of the set-up contract: `make test` and `make demo`.
# Each creates .venv when needed and installs the project into it.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: test demo bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[test]'
	# MAVProxy 1.8 as a test peer (issue 12), without its GUI/3-D requirements (VTK, opencv-python)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps 'mavproxy>=1.8,<1.9'
	touch $(STAMP)

test: $(STAMP)
	$(PY) -m pytest -q

demo: $(STAMP)
	$(VENV)/bin/lavlink demo --out demo-out

bench: $(STAMP)
	$(VENV)/bin/lavlink bench all --quick --out bench-out

clean:
	rm -rf $(VENV) demo-out bench-out .pytest_cache
