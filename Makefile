# The two commands of the README. Both create .venv and install the project themselves, with
# the exact versions of constraints.txt (the ranges are in pyproject.toml).
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
STAMP  := $(VENV)/.installed-stamp

.PHONY: demo test lint clean

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --upgrade pip
	$(VENV)/bin/python -m pip install -c constraints.txt -e '.[test]'
	touch $(STAMP)

demo: $(STAMP)
	MUJOCO_GL=egl $(VENV)/bin/gaitsim demo

test: $(STAMP)
	MUJOCO_GL=egl $(VENV)/bin/python -m pytest -n auto --maxprocesses=4 $(PYTEST_ARGS)

lint: $(STAMP)
	$(VENV)/bin/python -m pip install -c constraints.txt ruff
	$(VENV)/bin/ruff check gaitsim replay tests

clean:
	rm -rf $(VENV) build *.egg-info
