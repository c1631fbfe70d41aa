# Two commands for a newcomer: `make run` (the web twin) and `make test` (the whole suite).
# Both create .venv when it is missing and install the project into it.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test lint bench assets clean

$(STAMP): pyproject.toml setup.py twin/sensing/_measure.c twin/kinematics/_rss.c twin/kinematics/_serial.c twin/plant/_drives.c planner/_surface.c twin/kinematics/_small.h twin/_buffers.h
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	@# An editable install leaves the project's bytecode to the first import, which a machine with
	@# PYTHONDONTWRITEBYTECODE set never keeps: every process would compile every module again.
	$(PY) -m compileall -q twin planner app.py
	@# setup.py's C modules are optional: say which arithmetic this installation runs.
	@$(PY) -c "import twin.sensing.sensor as m, twin.kinematics.rss as r, twin.kinematics.serial as s, twin.plant.plant as p, twin.plant.sight as v, planner.surface as f; print(f'arithmetic: sensor {m.SENSOR_KERNEL}, 6-RSS kinematics {r.RSS_KERNEL}, arm kinematics {s.SERIAL_KERNEL}, drives {p.DRIVES_KERNEL}, lines of sight {v.SIGHT_KERNEL}, surface search {f.SURFACE_KERNEL}')"
	touch $(STAMP)

run: $(STAMP)
	$(PY) app.py $(ARGS)

test: $(STAMP)
	$(PY) -m ruff check twin planner tests app.py setup.py assets examples docs
	$(PY) -m ruff format --check twin planner tests app.py setup.py assets examples docs
	$(PY) -m mypy twin planner app.py
	$(VENV)/bin/lint-imports
	$(PY) -m pytest tests

lint: $(STAMP)
	$(PY) -m ruff check --fix twin planner tests app.py setup.py assets examples docs
	$(PY) -m ruff format twin planner tests app.py setup.py assets examples docs

bench: $(STAMP)
	$(PY) -m tests.bench.run_all

assets: $(STAMP)
	$(PY) assets/generate.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache build twin/sensing/_measure.*.so twin/kinematics/_rss.*.so twin/kinematics/_serial.*.so twin/plant/_drives.*.so planner/_surface.*.so
