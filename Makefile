# Every target creates its own virtual environment (.venv) from the pinned constraints first.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test lint bench reproduce fmu serve clean

$(STAMP): pyproject.toml requirements/constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -c requirements/constraints.txt -e ".[dev,service,fmu,hpc]"
	touch $(STAMP)

install: $(STAMP)

# One pytest worker per logical CPU (pytest-xdist); the tests of one file stay on one worker, so the
# fault tests never overlap one another and a module's shared server is started once.
test: $(STAMP)
	$(BIN)/pytest -n logical --dist loadfile --durations=20  # the slowest tests, to keep the suite fast

# ruff (lint and format), the architecture's import contracts (pyproject: tool.importlinter) and mypy on
# the model core and the service (pyproject: tool.mypy; .mypy/ maps the import root for it).
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	cd .mypy && ../$(BIN)/lint-imports --config ../pyproject.toml  # in .mypy/: see pyproject, tool.importlinter
	$(BIN)/mypy -p flexswim.fmu.model -p flexswim.service

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -c requirements/constraints.txt -e ".[bench]"
	$(BIN)/python bench/run.py --out docs/BENCHMARKS.md
	$(BIN)/python bench/fmu_steps.py --update docs/BENCHMARKS.md
	$(BIN)/python bench/lattice_study.py --update docs/BENCHMARKS.md
	$(BIN)/python bench/richardson_study.py --update docs/BENCHMARKS.md
	$(BIN)/python bench/fastmath_cost.py --update docs/BENCHMARKS.md
	$(BIN)/python bench/fast_wake.py --update docs/BENCHMARKS.md

# The paper's three studies with the default model, with the paper's own scheme (without and with
# the leading-edge suction) and with linear theory, then the comparison in docs/REPRODUCTION.md (cases are cached under results/*/cache).
reproduce: $(STAMP)
	$(BIN)/flexswim sweep paper --out results/paper
	$(BIN)/flexswim sweep paper --spec docs/paper-scheme.json --out results/paper-scheme
	$(BIN)/flexswim sweep paper --spec docs/paper-scheme-suction.json --out results/paper-scheme-suction
	$(BIN)/flexswim sweep paper --spec docs/linear-theory.json --out results/paper-linear
	$(BIN)/python bench/reproduction.py --out docs/REPRODUCTION.md

fmu: $(STAMP)
	$(BIN)/flexswim fmu build -o build/Swimmer.fmu

serve: $(STAMP)
	$(BIN)/flexswim serve

clean:
	rm -rf $(VENV) build *.egg-info
