# Two commands on a fresh machine (Python 3.11+):
#   make demo   install, migrate, seed the demo studies, serve on http://127.0.0.1:8000
#   make test   install and run the whole test suite
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
HOST   ?= 127.0.0.1
PORT   ?= 8000
# Where the demo keeps its database, media and logs (settings read the same variable).
VAR    := $(or $(KINOPSIS_VAR_DIR),var)

.PHONY: install demo test lint bench clean

$(BIN)/python:
	@$(PYTHON) -c 'import sys; sys.exit("Python 3.11+ is required, found " + sys.version.split()[0]) if sys.version_info < (3, 11) else None'
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	@touch $@

install: $(VENV)/.installed

demo: install
	$(BIN)/python manage.py migrate --noinput
	$(BIN)/python manage.py collectstatic --noinput --verbosity 0
	$(BIN)/python manage.py seed_demo --no-paper --defer-clips --base-url http://$(HOST):$(PORT)
	@# The server starts now; the demo study's 10 clips render in the background (it goes live
	@# when they are done, a minute or two), then the paper's two studies are built.
	@echo "rendering the demo study, then building the paper's two studies, in the background (log: $(VAR)/paper-studies.log)"
	@nohup sh -c '$(BIN)/python manage.py seed_demo --no-paper --base-url http://$(HOST):$(PORT) && \
		$(BIN)/python manage.py seed_demo --paper-only --base-url http://$(HOST):$(PORT)' > $(VAR)/paper-studies.log 2>&1 &
	$(BIN)/python manage.py runserver --noreload $(HOST):$(PORT)

# Test files run in parallel, one process per core (at most 4: each e2e file starts servers,
# workers or a browser of its own); TEST_JOBS=0 runs them in this process.
TEST_JOBS ?= auto

test: install
	$(BIN)/python -m pytest -n $(TEST_JOBS) --maxprocesses=4 --dist loadfile

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: install
	for b in bench/bench_*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) var .pytest_cache
