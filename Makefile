# skincli developer tasks. `make setup` then `make test` on a fresh Debian machine.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
EXTRAS ?= fast,generate,dask,fbx,plot,test
export PYOPENGL_PLATFORM ?= osmesa

.PHONY: setup system-deps test test-fast test-stress demo bench lint cat mannequin clean upgrade-deps

setup: system-deps $(BIN)/skincli
	@$(BIN)/python -c "import os; os.environ['PYOPENGL_PLATFORM']='osmesa'; \
	import pyrender; r = pyrender.OffscreenRenderer(8, 8); r.delete(); print('OSMesa works')"

# Debian's OSMesa (software OpenGL) for offscreen rendering, installed when missing and root.
system-deps:
	@if ! ldconfig -p | grep -q libOSMesa.so; then \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libosmesa6; \
	  else echo "libosmesa6 is missing: run 'sudo apt-get install libosmesa6'"; exit 1; fi; fi

# The tested versions of every dependency (constraints.txt), not the newest ones.
$(BIN)/skincli: pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q -c constraints.txt --upgrade pip
	$(BIN)/pip install -q -c constraints.txt -e ".[$(EXTRAS)]"
	@touch $@

# One pytest worker per CPU this process may use (pytest-xdist; nproc rather than xdist's
# "auto", which counts physical cores: 1 on a 2-vCPU machine with hyper-threading), each
# taking whole test files, so a file's module fixtures are made once. TEST_WORKERS=0 runs
# everything in this process.
TEST_WORKERS ?= $(shell nproc 2>/dev/null || echo 2)
PYTEST := $(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile

# The 15 slowest tests are listed after each run: the whole suite should stay under 10
# minutes on a 2-core machine.
test:
	$(PYTEST) --durations=15

test-fast:
	$(PYTEST) -x -m "not slow"

# The whole suite three times in a row while another process keeps every core busy:
# what a shared CI machine does to timing. Any failure stops it.
test-stress:
	$(BIN)/python tools/stress.py -- $(PYTEST) -p no:cacheprovider

# Newest versions the ranges in pyproject.toml allow, the whole suite, then (only if it
# passed) constraints.txt rewritten with what was tested.
upgrade-deps:
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q --upgrade --upgrade-strategy eager -e ".[$(EXTRAS)]"
	$(PYTEST)
	@{ sed -n '1,/^pip==/p' constraints.txt | sed '$$d'; \
	   echo "pip==$$($(BIN)/pip --version | cut -d' ' -f2)"; \
	   $(BIN)/pip freeze --exclude-editable | grep -v '^#'; } > constraints.txt.new
	@mv constraints.txt.new constraints.txt && echo "constraints.txt updated; commit it"

demo:
	$(BIN)/skincli render -o cat.mp4

bench:
	$(BIN)/python bench/run.py

lint:
	$(BIN)/ruff check skincli tests tools bench

cat:
	$(BIN)/python tools/make_cat.py assets/cat

mannequin:
	$(BIN)/python tools/make_mannequin.py assets/mannequin

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis cat.mp4
