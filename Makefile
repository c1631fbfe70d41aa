# Two commands for a newcomer: `make run` (the web twin) and `make test` (the whole suite).
# Both create .venv when it is missing and install the project into it.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# The compiled kernels' C sources and headers, from their one list (twin/native/registry.py),
# which setup.py builds: editing any of them reinstalls.
KERNEL_FILES := $(shell $(PYTHON) twin/native/registry.py)
ifeq ($(KERNEL_FILES),)
$(error $(PYTHON) twin/native/registry.py listed no kernel sources: is $(PYTHON) there?)
endif

.PHONY: run test lint bench assets docs clean

$(STAMP): pyproject.toml setup.py twin/native/registry.py $(KERNEL_FILES)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	@# An editable install leaves the project's bytecode to the first import, which a machine with
	@# PYTHONDONTWRITEBYTECODE set never keeps: every process would compile every module again.
	$(PY) -m compileall -q twin planner app.py
	@# setup.py's C modules are optional: say which arithmetic this installation runs (a warning
	@# names any kernel that was not built and what runs instead).
	@$(PY) -m twin.native
	touch $(STAMP)

run: $(STAMP)
	$(PY) app.py $(ARGS)

test: $(STAMP)
	$(PY) -m ruff check twin planner tests app.py setup.py assets examples docs
	$(PY) -m ruff format --check twin planner tests app.py setup.py assets examples docs
	$(PY) -m mypy twin planner app.py
	$(VENV)/bin/lint-imports
	@# Two processes, each taking whole files (a file's Chromium and app.py are its own): the
	@# browser tests mostly wait on real-time runs, so the suite's wall time fell from 16.5 to
	@# 11.3 min on 2 cores for the same CPU time.
	$(PY) -m pytest tests -n 2 --dist loadfile
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict --quiet

lint: $(STAMP)
	$(PY) -m ruff check --fix twin planner tests app.py setup.py assets examples docs
	$(PY) -m ruff format twin planner tests app.py setup.py assets examples docs

bench: $(STAMP)
	$(PY) -m tests.bench.run_all

# The documentation site into site/, the options page written from the option table first.
docs: $(STAMP)
	$(PY) -m docs.gen_options
	NO_MKDOCS_2_WARNING=1 $(PY) -m mkdocs build --strict

assets: $(STAMP)
	$(PY) assets/generate.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache build
	@# Every built kernel, of the list or left from an older one.
	find twin planner -name '*.so' -type f -print -delete
