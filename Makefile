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

# The main job. Until the paper study exists (issue 6) this is the passive
# 7-DOF-Coupling run at the paper's critical speed, 230 km/h.
main: $(STAMP)
	$(BIN)/saps run --model coupling --speed 230 --out results/main

test: $(STAMP)
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) results .pytest_cache
