# Two commands do everything on a fresh Debian machine:
#   make mission   set up, then run the main job: the FLIE mission in small-city end to end
#                  (writes missions/small-city and prints its summary)
#   make test      set up, then lint, type checks and the tests (ladybug; store and DSL tests
#                  again on kuzu)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: setup mission test lint typecheck pytest bench clean

# The main job installs only what it runs (the simulator and the learned perception of the
# vision extra); the tests install the dev extra.
$(VENV)/.mission-stamp: pyproject.toml scripts/setup-system.sh hatch_build.py
	PY=$(PY) scripts/setup-system.sh
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[sim,vision]'
	touch $@

$(STAMP): pyproject.toml scripts/setup-system.sh scripts/setup-analysis.sh hatch_build.py
	PY=$(PY) scripts/setup-system.sh
	scripts/setup-analysis.sh
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $@ $(VENV)/.mission-stamp

# The install compiles the planner's C search kernel (hatch_build.py); after an edit of
# planner/_csearch.c, setup and mission compile it again (a no-op when it is up to date).
setup: $(STAMP)
	$(BIN)/python scripts/build_kernel.py

mission: $(VENV)/.mission-stamp
	$(BIN)/python scripts/build_kernel.py
	rm -rf missions/small-city
	$(BIN)/lsg mission run small-city --seed 0 --out missions/small-city \
		--then "visit front-bumper-1 in Level-0 of car-6" \
		--then "visit tailgate-1 of truck-10" \
		--then "return to base"

lint: setup
	$(BIN)/ruff check .

typecheck: setup
	$(BIN)/mypy

# The tests run on one worker per core (pytest-xdist; `-n auto` is 2 on the 2-core CI machine).
# loadgroup keeps the tests that share a module-scoped fixture on one worker (conftest.py), and
# the workers take whole modules with slow tests first, in the order conftest.py sorts them.
XDIST := -n auto --dist loadgroup --no-loadscope-reorder

# The kuzu pass runs what reaches the engine: the store's tests and the DSL's (its Cypher goes
# to the engine as written). The planner's tests are not in it: the planner reads the mirror
# only, and every statement they make the library send to kuzu is also sent by the store and
# DSL tests (their own reference queries aside). Tests marked engine_independent check Python
# above the engine (e.g. the mirror's cache keys) and are left out of it too.
#
# Each pass writes its temporary files (pytest's tmp_path and the TMPDIR of every process it
# starts) in a fresh directory, removed after it, on /dev/shm where that is a writable tmpfs
# with 4 GB free, else in $TMPDIR or /tmp. A mission commits with fdatasync (about 70 for the
# two-car example, one or more per frame of a simulated mission): on disk each waits a few
# milliseconds with the core idle, on tmpfs it returns at once. No test depends on the disk:
# a SIGKILLed writer leaves the page cache as it was, on either.
TEST_TMP := $(shell df -Pk /dev/shm 2>/dev/null | awk 'NR == 2 && $$4 > 4000000 {print "/dev/shm"}' \
	| grep -q . && [ -w /dev/shm ] && echo /dev/shm || echo "$${TMPDIR:-/tmp}")
IN_TMP = tmp=$$(mktemp -d "$(TEST_TMP)/lsg-tests.XXXXXX") && trap 'rm -rf "$$tmp"' EXIT && TMPDIR=$$tmp

pytest: setup
	$(IN_TMP) LSG_REQUIRE_NATIVE=1 $(BIN)/pytest $(XDIST) --durations=25
	$(IN_TMP) LSG_ENGINE=kuzu $(BIN)/pytest $(XDIST) --durations=10 tests/lsg_db tests/dsl \
		-m "not ladybug_only and not engine_independent"

test: lint typecheck pytest

bench: setup
	$(BIN)/python bench/store.py

clean:
	rm -rf $(VENV) missions .pytest_cache .mypy_cache .ruff_cache
