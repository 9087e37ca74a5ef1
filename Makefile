# Two commands do all set-up on a fresh machine:
#   make demo   -- install into .venv, then run the main job on the bundled example
#   make test   -- install into .venv, then run the test suite (what .ci/run calls)
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint typecheck bench clean postgresql

$(STAMP): pyproject.toml
	@# open3d links against libusb; install it when missing and we are allowed to.
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0.so.0; then \
	  if [ "$$(id -u)" = 0 ]; then (apt-get update -qq && apt-get install -y -qq libusb-1.0-0) >/dev/null; \
	  else echo "open3d needs libusb-1.0-0: sudo apt-get install libusb-1.0-0" >&2; fi; fi
	@[ -x $(BIN)/python ] || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	@# torch first and pinned: pip takes the machine's CPU build instead of a multi-GB CUDA one.
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/ltmem demo --force

test: $(STAMP) postgresql typecheck
	$(BIN)/python -m pytest

# The tests start a throwaway PostgreSQL server (initdb, postgres); install Debian's when it is missing.
postgresql:
	@if ! [ -x "$$(pg_config --bindir 2>/dev/null)/initdb" ] && ! ls /usr/lib/postgresql/*/bin/initdb >/dev/null 2>&1; then \
	  if [ "$$(id -u)" = 0 ]; then (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq postgresql) >/dev/null; \
	  else echo "the tests need PostgreSQL's server: sudo apt-get install postgresql" >&2; exit 1; fi; fi

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# The code imports itself relatively, so editors and pyright follow it in a checkout of any name; mypy alone
# names modules after folders, so it sees the repository root as the package `ltmem` through a symlink.
typecheck: lint
	@mkdir -p build/typecheck && ln -sfn ../.. build/typecheck/ltmem
	cd build/typecheck && ../../$(BIN)/mypy --config-file ../../pyproject.toml -p ltmem

bench: $(STAMP)
	$(BIN)/ltmem bench

clean:
	rm -rf $(VENV) build *.egg-info
