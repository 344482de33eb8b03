# Two entry points: `make demo` runs the main job, `make test` the whole suite.
# Each sets itself up: toolchain (apt-get), venv with the package, firmware build.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
UNICORN_STAMP := $(VENV)/.unicorn-patched
FW_BUILD := build/firmware

.PHONY: demo test setup toolchain firmware lint bench clean

demo: setup firmware
	$(BIN)/cosim run testbenches/disk_seek_long.toml --out out/disk_seek_long

test: setup firmware
	$(BIN)/python -m pytest -q

lint: setup
	$(BIN)/ruff check .
	$(BIN)/mypy

bench: setup firmware
	./scripts/install-toolchain.sh --qemu
	$(BIN)/python bench/iss_speed.py
	$(BIN)/python bench/sync_overhead.py
	$(BIN)/python bench/demonstrators.py
	$(BIN)/python bench/profile_overhead.py
	$(BIN)/python bench/sweep_scaling.py

setup: toolchain $(STAMP) $(UNICORN_STAMP)

toolchain:
	./scripts/install-toolchain.sh

# Every native helper's C source and header: a changed one is rebuilt by the editable install.
$(STAMP): pyproject.toml setup.py $(shell find cosim -name '*.c' -o -name '*.h')
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[dev]'
	touch $@

# Unicorn rebuilt with cosim's changes (scripts/unicorn_patch.py), about a minute.
$(UNICORN_STAMP): $(STAMP) scripts/unicorn_patch.py scripts/unicorn_inline_clock.c scripts/build_unicorn.py
	$(BIN)/python scripts/build_unicorn.py
	touch $@

firmware: toolchain
	$(MAKE) -C firmware BUILD=$(CURDIR)/$(FW_BUILD)

clean:
	rm -rf build $(VENV)
