# `make demo` and `make test` each build .venv on first use, install piars into it, then run.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.piars-installed

.PHONY: demo test lint clean-venv

# constraints.txt holds the exact tested versions (torch: the CPU build on the machines' disk).
EXTRAS ?= dev,ray,onnx,tensorboard

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e '.[$(EXTRAS)]'
	# numba's kernels compile here, once, rather than silently at the first reset()
	$(PY) -m piars.envs.kernels
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/piars demo

# The suite without the statistical checks marked slow (minutes each; `pytest -m slow` runs
# them). pytest exits 5 when it collects no tests, all deselected included: treat that as the
# failure it is.
test: $(STAMP)
	$(PY) -m pytest -m "not slow"; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests: failing"; exit 1; fi; \
	exit $$rc

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks

clean-venv:
	rm -rf $(VENV)
