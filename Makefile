# sphgrid: set-up, tests and the main job.  Every target sets up what it needs.
PY := .venv/bin/python
export NUMBA_CACHE_DIR := $(CURDIR)/.cache/numba
export MPLBACKEND := Agg

.PHONY: setup test test-slow demo lint clean

setup:
	@bash tools/setup.sh

test: setup
	$(PY) -m pytest

test-slow: setup
	$(PY) -m pytest -m slow

demo: setup
	.venv/bin/sphgrid show bb93
	.venv/bin/sphgrid plan bb93 --rho 1e-13

lint: setup
	.venv/bin/ruff check .

clean:
	rm -rf .venv .cache/numba build *.egg-info
