# skincli developer tasks. `make setup` then `make test` on a fresh Debian machine.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
export PYOPENGL_PLATFORM ?= osmesa

.PHONY: setup system-deps test test-fast demo bench lint cat clean

setup: system-deps $(BIN)/skincli
	@$(BIN)/python -c "import os; os.environ['PYOPENGL_PLATFORM']='osmesa'; \
	import pyrender; r = pyrender.OffscreenRenderer(8, 8); r.delete(); print('OSMesa works')"

# Debian's OSMesa (software OpenGL) for offscreen rendering, installed when missing and root.
system-deps:
	@if ! ldconfig -p | grep -q libOSMesa.so; then \
	  if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libosmesa6; \
	  else echo "libosmesa6 is missing: run 'sudo apt-get install libosmesa6'"; exit 1; fi; fi

$(BIN)/skincli: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[fast,generate,dask,test]"
	@touch $@

test:
	$(BIN)/python -m pytest

test-fast:
	$(BIN)/python -m pytest -x -m "not slow"

demo:
	$(BIN)/skincli render -o cat.mp4

bench:
	$(BIN)/python bench/run.py

lint:
	$(BIN)/ruff check skincli tests tools bench

cat:
	$(BIN)/python tools/make_cat.py assets/cat

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis cat.mp4
