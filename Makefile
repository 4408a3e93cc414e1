# Two entry points (README): `make run` and `make test`. Both create .venv if missing and install
# the project into it; the install is redone only when pyproject.toml changes.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
SCENARIO ?= scenarios/default.yaml
PYTEST_ARGS ?=

.PHONY: run test format test-ray test-rl soak bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	# torch is pinned to 2.13.0 (the CPU build); see pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $@

run: $(STAMP)
	$(BIN)/twin run $(SCENARIO)

# lint and format are checked first (ruff, configured in pyproject.toml); `make format` applies them
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

format: $(STAMP)
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

# the Ray executor against the process pool, in a venv of its own with the optional `ray` extra
test-ray:
	test -x .venv-ray/bin/python || $(PYTHON) -m venv .venv-ray
	.venv-ray/bin/python -m pip install --quiet -e '.[test,ray]'
	.venv-ray/bin/python -m pytest -q tests/test_bench_runner.py -k ray

# the RL trainers (stable-baselines3, d3rlpy), in a venv of their own with the optional `rl` extra
test-rl:
	test -x .venv-rl/bin/python || $(PYTHON) -m venv .venv-rl
	.venv-rl/bin/python -m pip install --quiet -e '.[test,rl]'
	.venv-rl/bin/python -m pytest -q tests/test_rl_train.py

soak: $(STAMP)
	$(BIN)/python -m pytest -q -m slow -s $(PYTEST_ARGS)

bench: $(STAMP)
	for script in benchmarks/*.py; do $(BIN)/python $$script || exit 1; done

clean:
	rm -rf $(VENV) .venv-ray .venv-rl .pytest_cache renders/*/
