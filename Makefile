# Two commands do everything on a fresh machine (python3 with venv is all it needs):
#   make main   set up .venv and run the main job
#   make test   set up .venv and run the tests
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.saps-installed

.PHONY: main test setup clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

# The main job: the paper study with the default vehicle on the detailed
# Exudyn plant (every figure and table, then results/paper/report.html).
# Resumable: rerun the same command after an interruption.
main: $(STAMP)
	$(BIN)/saps paper --out results/paper

test: $(STAMP)
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) results .pytest_cache
