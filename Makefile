# Coachable: `make serve` runs the study server with a demo study, `make test` runs the suite.
HOST ?= 127.0.0.1
PORT ?= 8000
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
DEV_STAMP := $(VENV)/.installed-dev
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: serve demo test test-postgres test-slow soak lint bench browser clean results

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

# torch first, pinned: 2.13.0 is the CPU build; a range alone could pull a CUDA build.
$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e .
	touch $@

$(DEV_STAMP): $(STAMP)
	$(BIN)/pip install --quiet -e '.[dev,ray,postgres,minari,bench,envs]'
	touch $@

# Debian packages the tests drive: Chromium for the browser tests (never a downloaded browser
# build), docker-compose to validate docker-compose.yml, nginx and openssl for the proxy test.
browser:
	@{ command -v chromium && command -v docker-compose && command -v openssl && \
		PATH="$$PATH:/usr/sbin" command -v nginx; } >/dev/null || { \
		$(SUDO) apt-get update -qq && \
		$(SUDO) env DEBIAN_FRONTEND=noninteractive apt-get install -y -qq \
			chromium docker-compose nginx openssl; }

# Creates and migrates ./coachable.db on first start and seeds the demo study.
serve: $(STAMP)
	$(BIN)/coachable serve --host $(HOST) --port $(PORT)

demo: $(STAMP)
	$(BIN)/coachable demo mountain_car --out demo

test: $(DEV_STAMP) browser
	$(BIN)/python -m pytest -q

# The same suite against a throwaway PostgreSQL cluster on loopback (installs postgresql).
test-postgres: $(DEV_STAMP) browser
	bash scripts/postgres-test.sh

# The full reproductions of the thesis's simulations (minutes each).
test-slow: $(DEV_STAMP)
	$(BIN)/python -m pytest -q -m slow

# The simulation results over three experiment seeds each, into docs/results.md (about an hour
# on 2 cores; runs are kept in results/ and resumed). SEEDS=5 or EXPERIMENTS="gridworld taxi".
SEEDS ?= 3
EXPERIMENTS ?=
results: $(STAMP)
	$(BIN)/coachable results $(EXPERIMENTS) --seeds $(SEEDS)

# Twenty live sessions for ten minutes: memory stays flat, no row is lost.
soak: $(DEV_STAMP)
	$(BIN)/python -m pytest -q -s -m soak

lint: $(DEV_STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(STAMP)
	$(BIN)/python benchmarks/frames.py
	$(BIN)/python benchmarks/agents.py

clean:
	rm -rf $(VENV) build *.egg-info
