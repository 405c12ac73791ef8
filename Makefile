# Every target sets up .venv itself on a fresh machine, from the committed locks (requirements/*.txt):
# an upstream release cannot change what gets installed.  `make lock` regenerates the locks.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCKS := requirements
PIN_THREADS := OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1

.PHONY: demo test lint bench docs reproduce lock clean

# The lock first (pinned pip and setuptools, then every package with its hash), then the project
# itself without dependencies: pip refuses an editable install in hash-checking mode.
$(STAMP): pyproject.toml $(LOCKS)/bootstrap.txt $(LOCKS)/dev.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --require-hashes -r $(LOCKS)/bootstrap.txt
	$(BIN)/python -m pip install -q --require-hashes -r $(LOCKS)/dev.txt
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m baselines.cli demo

# Headless Chromium for the documentation site's browser test (Debian's package; CI runs as root).
CHROMIUM := /usr/bin/chromium
$(CHROMIUM):
	apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

test: $(STAMP) $(CHROMIUM) lint
	$(PIN_THREADS) $(BIN)/python -m pytest -q -n 2 --dist loadgroup --durations=15

bench: $(STAMP)
	$(BIN)/python -m baselines.cli bench

# Every experiment at full size; prints the expected duration (docs/durations.json) first.
reproduce: $(STAMP)
	$(BIN)/python -m baselines.cli reproduce all --full

docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 DISABLE_MKDOCS_2_WARNING=true $(BIN)/python -m mkdocs build --strict

# Regenerate the locks from pyproject.toml and requirements/*.in (UPGRADE=1 moves every pin to the
# newest release the ranges admit; otherwise pins move only where a range forces them).
PIP_COMPILE = $(BIN)/pip-compile --quiet --generate-hashes --strip-extras --no-build-isolation \
	--no-emit-index-url --no-emit-find-links $(if $(UPGRADE),--upgrade)
APP_LOCK = $(PIP_COMPILE) --unsafe-package ilqg-envs --unsafe-package pip --unsafe-package setuptools
lock: $(STAMP)
	$(PIP_COMPILE) --allow-unsafe -o $(LOCKS)/bootstrap.txt $(LOCKS)/bootstrap.in
	$(APP_LOCK) -o $(LOCKS)/core.txt pyproject.toml
	$(APP_LOCK) --all-extras -o $(LOCKS)/dev.txt pyproject.toml $(LOCKS)/torch-cpu.in
	$(APP_LOCK) -o $(LOCKS)/floor.txt pyproject.toml $(LOCKS)/floor.in
	$(APP_LOCK) -o $(LOCKS)/agilerl.txt pyproject.toml $(LOCKS)/agilerl.in

clean:
	rm -rf $(VENV) results site
