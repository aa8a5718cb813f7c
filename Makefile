# mansoc — set-up and the main jobs. Every target creates the virtual environment if needed.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
DEMO_CONFIG ?= configs/fig10_four_fingers.yaml
# pytest-xdist processes for make test (a file per worker at a time): the machines have two cores
TEST_WORKERS ?= 2

.PHONY: demo test lint typecheck unit bench mutation figures clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,sim,cluster]'
	$(BIN)/python -m mansoc.domain.kernels
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/mansoc run $(DEMO_CONFIG)

lint: $(STAMP)
	$(BIN)/ruff check mansoc tests benchmarks
	$(BIN)/ruff format --check mansoc tests benchmarks

typecheck: $(STAMP)
	$(BIN)/mypy mansoc

# A real-time simulation shares the two cores with nothing else (marker "alone": a gait whose
# timing a parallel test's load would change); everything else runs on TEST_WORKERS workers.
unit: $(STAMP)
	$(BIN)/pytest -q -n $(TEST_WORKERS) --dist loadfile --durations=15 -m "not alone"
	$(BIN)/pytest -q -m alone --durations=5

test: lint typecheck unit

bench: $(STAMP)
	$(BIN)/python benchmarks/run.py

# Mutation testing of the maths modules (hours; benchmarks/MUTATION.md). MUTATION_ARGS, e.g.
# "--sample 20" or "--modules task arm", narrows it.
mutation: $(STAMP)
	$(BIN)/python benchmarks/mutation.py $(MUTATION_ARGS)

figures: $(STAMP)  # docs/figures/*.png and their manifest (tests/io/test_plots.py checks it)
	$(BIN)/python docs/make_figures.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
