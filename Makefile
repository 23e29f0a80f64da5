# Two commands do everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
CONSTRAINTS := constraints/dev.txt

.PHONY: demo test lint bench bench-smoke fuzz case-study example-sb3 clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# Stamp files: reinstall when pyproject.toml or the pins change.
$(VENV)/.installed-core: $(BIN)/python pyproject.toml $(CONSTRAINTS)
	$(BIN)/python -m pip install -q -c $(CONSTRAINTS) -e '.[plot]'
	touch $@

$(VENV)/.installed-dev: $(BIN)/python pyproject.toml $(CONSTRAINTS)
	$(BIN)/python -m pip install -q -c $(CONSTRAINTS) -e '.[dev,rl,plot]'
	touch $@ $(VENV)/.installed-core

demo: $(VENV)/.installed-core
	$(BIN)/ivspec lint specs/panda_workspace.ivs
	$(BIN)/ivspec fmt specs/panda_workspace.ivs
	$(BIN)/ivspec check examples/quickstart/model.onnx examples/quickstart/props.ivs || test $$? -le 2

test: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: $(VENV)/.installed-dev
	$(BIN)/python -m bench

bench-smoke: $(VENV)/.installed-dev
	$(BIN)/python -m bench --smoke

# A long fuzz run of lint, fmt and check (tests/fuzz); bench/fuzz.py keeps and shrinks every failure.
FUZZ_EXAMPLES ?= 5000
fuzz: $(VENV)/.installed-dev
	IVSPEC_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) $(BIN)/python -m pytest tests/fuzz -q

# The Panda case study: verify A and B, shield them, 10,000 episodes each, write docs/case-study.md.
case-study: $(VENV)/.installed-dev
	$(BIN)/python examples/panda/case_study.py

# The Stable-Baselines3 example (examples/sb3): check the committed PPO CartPole actor and
# critic; each spec has a VIOLATED property on purpose, so only exit 3 or 4 fails. TRAIN=1
# trains and exports them first (about a minute).
example-sb3: $(VENV)/.installed-dev
	if [ "$(TRAIN)" = 1 ]; then $(BIN)/python examples/sb3/train.py; fi
	$(BIN)/ivspec check examples/sb3/ppo_cartpole.onnx examples/sb3/props.ivs || test $$? -le 2
	$(BIN)/ivspec check examples/sb3/ppo_cartpole_value.onnx examples/sb3/value.ivs || test $$? -le 2

clean:
	rm -rf $(VENV) build dist *.egg-info
