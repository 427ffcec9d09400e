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

# The main job: the paper study with the default vehicle (every figure and
# table, then results/paper/report.html). It runs on the 7-DOF-Coupling plant
# until the detailed Exudyn plant is fast enough for the whole study in
# 15 minutes (see docs/status.md); `saps paper --plant detailed` is the full one.
main: $(STAMP)
	$(BIN)/saps paper --plant coupling --out results/paper

test: $(STAMP)
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) results .pytest_cache
