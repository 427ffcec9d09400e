# Two commands do everything on a fresh machine (python3 with venv is all it needs):
#   make main   set up .venv and run the main job
#   make test   set up .venv and run the tests
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.saps-installed
TESTS  := $(VENV)/.saps-test-installed
# pip compiles every installed module one file at a time (15 s of the 28 s
# install, measured on 2 cores); compileall does the same on all cores
# afterwards.  The main job installs no test tools (pytest, selenium, ...).
INSTALL := $(BIN)/python -m pip install --quiet --no-compile -c constraints.txt
COMPILE := $(BIN)/python -m compileall -q -q -j 0 $(VENV)/lib

.PHONY: main test setup clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(INSTALL) -e .
	$(COMPILE)
	touch $(STAMP)

$(TESTS): $(STAMP)
	$(INSTALL) -e '.[test]'
	$(COMPILE)
	touch $(TESTS)

setup: $(TESTS)

# The main job: the paper study with the default vehicle on the detailed
# Exudyn plant (every figure and table, then results/paper/report.html).
# Resumable: rerun the same command after an interruption.
main: $(STAMP)
	$(BIN)/saps paper --out results/paper

test: $(TESTS)
	$(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) results .pytest_cache
