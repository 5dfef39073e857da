# loadcam — the two commands a fresh machine needs are `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: test lint typecheck pytest demo bench clean golden

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check loadcam tests bench
	$(BIN)/ruff format --check loadcam tests bench

typecheck: $(STAMP)
	$(BIN)/mypy

# Two workers, one test file each at a time (module fixtures are built once; a file's
# tests share its ports and processes); tests/conftest.py keeps their free ports apart.
# Tests marked `realtime` judge a flight flown on the wall clock: they run afterwards,
# alone, so the other worker's load cannot starve the simulated vehicle.
pytest: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 --dist loadfile -m "not realtime"
	$(BIN)/python -m pytest -q -m realtime

test: lint typecheck pytest

demo: $(STAMP)
	$(BIN)/loadcam demo

bench: $(STAMP)
	$(BIN)/loadcam bench

# Regenerate the generated test references: recorded-frame replays, config/reference.yaml.
golden: $(STAMP)
	$(BIN)/python -m loadcam.tools.update_golden
	$(BIN)/python -m loadcam.tools.wire_golden
	$(BIN)/python -m loadcam.tools.control_golden
	$(BIN)/python -m loadcam.tools.sim_golden
	$(BIN)/python -m loadcam.tools.config_reference

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache build *.egg-info
