# Quick start: `make demo` runs the main job on the default object, `make test` the test suite.
# Both create a venv and install hardprobe into it, with the exact tested versions from
# requirements/py<X.Y>.txt when there is one, when missing or out of date.
#
# PYTHON picks the interpreter (default python3.11, the oldest supported; 3.11 to 3.13 are tested):
#   make test PYTHON=python3.13     -> venv .venv-3.13
# TEST_WORKERS is the number of pytest-xdist workers of `make test` (default 2, this machine's
# cores).
# The default interpreter uses .venv; any other one .venv-<X.Y>. `make lock PYTHON=...` rewrites
# that interpreter's lock file from a fresh venv with the newest versions pyproject.toml allows.

PYTHON ?= python3.11
TEST_WORKERS ?= 2
# The interpreter's path: $(PYTHON) when it runs, else pyenv's copy of that name (pyenv's shims
# only run the versions pyenv has selected).
PY := $(shell $(PYTHON) -c 'import sys; print(sys.executable)' 2>/dev/null || \
        ls -d $${PYENV_ROOT:-$$HOME/.pyenv}/versions/*/bin/$(PYTHON) 2>/dev/null | tail -n 1)
PYVER := $(if $(PY),$(shell $(PY) -c 'import sys; print("%d.%d" % sys.version_info[:2])'))
VENV  ?= $(if $(filter python3.11,$(PYTHON)),.venv,.venv-$(PYVER))
BIN   := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK  := requirements/py$(PYVER).txt

.PHONY: setup demo test lint lock clean system-deps check-python

setup: $(STAMP)

check-python:
	@test -n "$(PYVER)" || { echo "$(PYTHON) not found: hardprobe needs Python 3.11 to 3.13"; exit 1; }

# Open3D loads Debian's libusb-1.0 at import; pip cannot bring it.
system-deps:
	@if ! ldconfig -p | grep -q 'libusb-1.0.so.0'; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing Debian's libusb-1.0-0 (needed by Open3D)"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libusb-1.0-0; \
	  else \
	    echo "Open3D needs Debian's libusb-1.0-0; run: sudo apt-get install -y libusb-1.0-0"; exit 1; \
	  fi; \
	fi

$(STAMP): pyproject.toml $(wildcard $(LOCK)) | check-python system-deps
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	if [ -f $(LOCK) ]; then \
	  $(BIN)/python -m pip install -q -r $(LOCK) && $(BIN)/python -m pip install -q --no-deps -e .; \
	else \
	  echo "no $(LOCK): installing the newest versions pyproject.toml allows"; \
	  $(BIN)/python -m pip install -q -e '.[test]'; \
	fi
	touch $(STAMP)

demo: setup
	$(BIN)/hardprobe simulate

# pytest-xdist workers, one work unit a test module, the hardware modules one unit (never two
# of them at once), the longest units first (tests/conftest.py). One BLAS thread a process:
# TEST_WORKERS workers (and the sessions they start) already fill the cores, and OpenBLAS's own
# threads would only wait on each other (README, Tests).
test: setup
	OPENBLAS_NUM_THREADS=1 $(BIN)/python -m pytest -q -n $(TEST_WORKERS)

lint: setup
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

# The lock file of $(PYTHON): every package (and version) a fresh `pip install '.[test]'` takes.
lock: check-python system-deps
	rm -rf .venv-lock
	$(PY) -m venv .venv-lock
	.venv-lock/bin/python -m pip install -q --upgrade pip
	.venv-lock/bin/python -m pip install -q '.[test]'
	mkdir -p requirements
	{ echo "# The tested set for Python $(PYVER): \`make lock PYTHON=$(PYTHON)\` wrote it (pip freeze)."; \
	  .venv-lock/bin/python -m pip freeze --exclude hardprobe; } > $(LOCK)
	rm -rf .venv-lock build

clean:
	rm -rf .venv .venv-* build *.egg-info
