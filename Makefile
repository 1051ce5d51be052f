# sphgrid: set-up, tests and the main job.  Every target sets up what it needs.
PY := .venv/bin/python
export NUMBA_CACHE_DIR := $(CURDIR)/.cache/numba
export MPLBACKEND := Agg

.PHONY: setup test test-slow demo lint clean

setup:
	@bash tools/setup.sh

test: setup
	.venv/bin/ruff check .
	$(PY) -m pytest

test-slow: setup
	$(PY) -m pytest -m slow

DEMO_SET := --set sph.n_particles=10000 --set grid.levels=2 --set grid.mirror_z=true

demo: setup
	.venv/bin/sphgrid run bb93 --solver both $(DEMO_SET) --until 1.25 --out runs/demo --force
	.venv/bin/sphgrid compare runs/demo/grid runs/demo/sph --out runs/demo/compare \
	    --slice-times 1.0,1.1,1.2,1.25 --fragment-times 1.2,1.25

lint: setup
	.venv/bin/ruff check .

clean:
	rm -rf .venv .cache/numba build *.egg-info
