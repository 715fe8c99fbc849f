# Two commands for a fresh machine (README): `make demo` and `make test`.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

$(BIN)/volcano-sph: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev]"
	touch $@

setup: $(BIN)/volcano-sph

demo: setup
	$(BIN)/pip install -q -e ".[render]"
	$(BIN)/volcano-sph run cases/dam_break.toml --out runs/dam_break --overwrite
	$(BIN)/volcano-sph render runs/dam_break

# The paper's Fig 6 (slope: constant | dynamic viscosity) and Fig 7 (CASA: basic coupling | ground
# friction): four runs and two `volcano-sph compare` commands -> reports/fig6_slope.png, fig7_casa.png
# (+ .json records checked by `volcano-sph validate --stale`); ~10 min on 2 cores.
FIG = runs/figures
figures: setup
	$(BIN)/pip install -q -e ".[render]"
	$(BIN)/volcano-sph run cases/slope.toml --end-time 2 --no-progress --overwrite --out $(FIG)/slope_dynamic
	$(BIN)/volcano-sph run cases/slope.toml --end-time 2 --no-progress --overwrite --out $(FIG)/slope_constant \
	  --set 'effects.viscosity={model = "morris1997", wall = "no_slip"}'
	$(BIN)/volcano-sph compare $(FIG)/slope_constant $(FIG)/slope_dynamic --times 0.5 1 2 --layout rows \
	  --labels "constant viscosity" "dynamic viscosity (eq 3)" --source cases/slope.toml --source Makefile --out reports/fig6_slope.png
	$(BIN)/volcano-sph run cases/casa.toml --no-progress --overwrite --out $(FIG)/casa_friction
	$(BIN)/volcano-sph run cases/casa.toml --no-progress --overwrite --out $(FIG)/casa_basic \
	  --set effects.friction.coefficient=0
	$(BIN)/volcano-sph compare $(FIG)/casa_basic $(FIG)/casa_friction --times 0.5 1 2 --layout columns \
	  --labels "basic coupling (eq 6)" "ground friction (eq 8-9)" --source cases/casa.toml --source Makefile --out reports/fig7_casa.png

test: setup
	$(BIN)/python -m pytest -q -m "not slow"

bench: setup
	$(BIN)/python -m benchmarks.bench_step --counts 10000 30000

# The dam break's accuracy-cost surface on a local Dask cluster (README "Sweeps"): resolution x eta,
# two repeats -> runs/sweep_dam_break/sweep.nc, copied with its figure to reports/sweeps/ (~6 min)
sweep-demo: setup
	$(BIN)/pip install -q -e ".[sweep]"
	$(BIN)/volcano-sph sweep cases/dam_break.toml --set solver.end_time=0.25 --no-progress \
	  --vary solver.particle_spacing=0.04,0.03,0.025 --vary solver.max_density_error=0.03,0.01,0.003 \
	  --repeat 2 --out runs/sweep_dam_break
	mkdir -p reports/sweeps && cp runs/sweep_dam_break/sweep.nc reports/sweeps/dam_break.nc \
	  && cp runs/sweep_dam_break/sweep.png reports/sweeps/dam_break.png

.PHONY: setup demo test bench figures sweep-demo
