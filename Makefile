# geods — the two set-up commands are `make run` (main job) and `make test` (tests).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-$(shell cat pyproject.toml | cksum | cut -d' ' -f1)
PROFILE ?= full
N_JOBS  ?= 2
TEST_JOBS ?= 2
# The full profile rewrites the results pages docs/results/<table>.md; DOCS= (empty) writes none.
DOCS    ?= $(if $(filter full,$(PROFILE)),docs/results,)
export MPLBACKEND := Agg

.PHONY: install run test test-slow bench obstacles lasa-defaults grid-check reproduce-robot reproduce-tables benchmark-lasa clean-runs help

help:
	@echo "make run               install, generate arm2_demo1, train 1st/2nd order, evaluate, figures + table"
	@echo "make test              fast test suite on TEST_JOBS=2 pytest-xdist workers (~5 min on 2 cores; TEST_JOBS=0: one process)"
	@echo "make test-slow         the long tests (training to convergence, quick protocol)"
	@echo "make bench             closed form vs autodiff oracle, training-step and rollout timings"
	@echo "make obstacles         the obstacle-avoidance scenario table (flat fields + a learned arm2 field)"
	@echo "make lasa-defaults     LASA with the default options: train + evaluate each shape, grid check"
	@echo "make grid-check        LASA: the grid check against a reference (and the fixed-step check), every shape"
	@echo "make reproduce-robot   train the Franka models, simulate the three controllers, robot table"
	@echo "make reproduce-tables  the paper's tables, the obstacle and robot tables (PROFILE=quick for a smoke run; N_JOBS=2 workers)"
	@echo "make benchmark-lasa    LASA: 30 shapes x EF/1st/2nd x 3 seeds + grid stability (PROFILE=quick: 2 shapes)"

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	rm -f $(VENV)/.installed-*
	touch $@

run: install
	$(BIN)/python -m geods_cli.main_job

test: install
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist worksteal

test-slow: install
	$(BIN)/python -m pytest -q -m slow

bench: install
	$(BIN)/python -m geods_cli.bench

obstacles: install
	$(BIN)/geods reproduce profile=$(PROFILE) tables=[obstacles] $(if $(DOCS),docs_dir=$(DOCS)) $(ARGS)

lasa-defaults: install
	$(BIN)/geods reproduce profile=$(PROFILE) tables=[lasa_defaults] $(if $(DOCS),docs_dir=$(DOCS)) $(ARGS)

grid-check: install
	$(BIN)/geods reproduce profile=$(PROFILE) tables=[grid_check] $(if $(DOCS),docs_dir=$(DOCS)) $(ARGS)

reproduce-robot: install
	$(BIN)/geods reproduce profile=$(PROFILE) tables=[robot] $(if $(DOCS),docs_dir=$(DOCS)) $(ARGS)

reproduce-tables: install
	$(BIN)/geods reproduce profile=$(PROFILE) sweep.n_jobs=$(N_JOBS) $(if $(DOCS),docs_dir=$(DOCS)) $(ARGS)

benchmark-lasa: install
	$(BIN)/geods lasa profile=$(PROFILE) sweep.n_jobs=$(N_JOBS) $(if $(DOCS),docs_dir=$(DOCS)) $(ARGS)

clean-runs:
	@echo "runs/ holds your results; remove it by hand if you really mean it"
