# The two commands a newcomer needs: `make run` and `make test`.
# Each creates its own virtual environment (.venv) from the project's own files.
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
SCENARIO ?= paper-blender-6
OUT ?= runs/$(SCENARIO)

.PHONY: run test setup lint clean

# the example plugins (examples/shoal-examples, docs/plugins.md) are installed too: the
# suite runs them through shoal by their entry-point names
$(BIN)/shoal: pyproject.toml examples/shoal-examples/pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	$(BIN)/pip install -q --no-deps -e examples/shoal-examples
	touch $(BIN)/shoal

setup: $(BIN)/shoal

run: setup
	$(BIN)/shoal run $(SCENARIO) --out $(OUT)

lint: setup
	$(BIN)/ruff check .

test: setup
	$(BIN)/ruff check .
	$(BIN)/pytest

clean:
	rm -rf $(VENV) runs build *.egg-info
