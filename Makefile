# Both targets create or reuse .venv at the repo root and install everything they need.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.tether-installed
# worlds at once on Ray workers (make run WORKERS=2); 1 runs in one process, without Ray
WORKERS ?= 1
export MUJOCO_GL ?= egl

.PHONY: run test lint bench system-deps clean

system-deps:
	@bash scripts/install_system_deps.sh

$(STAMP): pyproject.toml
	@$(MAKE) --no-print-directory system-deps
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	@touch $(STAMP)

run: $(STAMP)
	$(BIN)/tether quickstart --out runs/default --num 10 --workers $(WORKERS)
	$(BIN)/tether play --out runs/default/play --demos runs/default/demos --attempts 30 --workers $(WORKERS)

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/lint-imports
	@# a crash of pytest itself names the test it was in (tests/conftest.py writes .pytest-running)
	@rm -f .pytest-running
	TETHER_TEST_TRACE=.pytest-running $(BIN)/python -m pytest || { rc=$$?; \
	  test -f .pytest-running && echo "pytest died (exit $$rc) inside $$(cat .pytest-running)" >&2; exit $$rc; }

bench: $(STAMP)
	$(BIN)/python benchmarks/sim_speed.py --out runs/bench

clean:
	rm -rf runs build dist *.egg-info
