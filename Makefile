# Two commands do all set-up: `make demo` (convert + render the sample) and `make test`.
#
# One virtual environment per Blender generation, chosen by PY_VERSION:
#   PY_VERSION=3.11  Blender 5.0      bpy 5.0.1, numpy 1.x   .venv     (default of make test)
#   PY_VERSION=3.13  Blender 5.1-5.2  bpy 5.2.3, numpy 2.x   .venv313  (make test313)
# The interpreter is found by .ci/find_python (PATH, then pyenv's versions, so a pyenv Python
# that is installed but not global is found too); PYTHON=/path/to/python overrides it.
PY_VERSION_DEFAULT := 3.11
FIND_PYTHON := .ci/find_python
# make demo alone uses the newest LTS whose Python is here: Blender 5.2 (3.13), else 5.0 (3.11).
ifeq ($(origin PY_VERSION)$(MAKECMDGOALS),undefineddemo)
PY_VERSION := $(if $(shell $(FIND_PYTHON) 3.13),3.13,$(PY_VERSION_DEFAULT))
endif
PY_VERSION ?= $(PY_VERSION_DEFAULT)
VENV := $(if $(filter $(PY_VERSION_DEFAULT),$(PY_VERSION)),.venv,.venv$(subst .,,$(PY_VERSION)))
PYTHON ?= $(shell $(FIND_PYTHON) $(PY_VERSION))
PY := $(VENV)/bin/python
# Downloads (bpy is about 400 MB, vtk 80-140 MB) are cached here and reused by every later run
# and by CI: pip's cache, and wheel folders pip also looks into (the vtk wheels of
# `make extension`; a pre-downloaded bpy wheel may sit in wheels313).
CACHE := $(HOME)/.cache/label-volumes
export PIP_CACHE_DIR ?= $(CACHE)/pip
FIND_LINKS := $(PIP_FIND_LINKS) $(wildcard $(CACHE)/wheels $(CACHE)/wheels$(subst .,,$(PY_VERSION)))
STAMP := $(VENV)/.installed

.PHONY: demo test test313 test-all lint format bench extension clean

$(STAMP): pyproject.toml
	@test -x $(PY) || test -n "$(PYTHON)" || { echo "Python $(PY_VERSION) not found (PATH, pyenv):" \
		"install it (README, Set-up) or pass PYTHON=/path/to/python$(PY_VERSION)" >&2; exit 1; }
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip>=24" "setuptools>=68"
	$(PY) -m pip install --quiet $(addprefix --find-links ,$(FIND_LINKS)) -e ".[blender,dev,atlases]"
	@touch $(STAMP)

demo: $(STAMP)
	@echo "demo on Python $(PY_VERSION) ($(VENV))"
	$(VENV)/bin/label-volumes convert data/sample_labels.mha --colors data/sample_colors.txt -o build/demo/atlas --force
	$(VENV)/bin/label-volumes render build/demo/atlas -o build/demo/sample.png --size 512 512 \
		--clip-plane -12.8 2.8 48.8 0 1 0
	@echo "demo picture: build/demo/sample.png"

test: $(STAMP)
	$(PY) -m pytest

# The suite on Blender 5.2 LTS (Python 3.13); fails if Python 3.13 is not installed.
test313:
	@$(MAKE) --no-print-directory test PY_VERSION=3.13

# Both suites; a missing interpreter is skipped with a message (what .ci/run does).
test-all:
	@$(MAKE) --no-print-directory test PY_VERSION=3.11
	@if $(FIND_PYTHON) 3.13 >/dev/null; then $(MAKE) --no-print-directory test PY_VERSION=3.13; \
	else echo "SKIPPED: the Blender 5.2 suite (Python 3.13 not found on PATH or in pyenv)"; fi

# lint-imports checks the layers in pyproject.toml's [tool.importlinter] on the package that the
# editable install of $(STAMP) maps to this folder (grimp finds it with importlib); no cache
# folder is written into the package.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/lint-imports --no-cache --no-logo

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(PY) benchmarks/convert.py

# Blender extension zips, one per platform in blender_manifest.toml (linux-x64, windows-x64,
# macos-arm64) and Blender generation (addon/compat.py BLENDER_PYTHON):
# dist/label_volumes-<version>-blender5.0-<platform>.zip (Blender 5.0 only, the cp311 wheels) and
# dist/label_volumes-<version>-blender5.1_and_later-<platform>.zip (the cp313 wheels), each with
# the vtk installed in the venv. The wheels (80-140 MB each) are downloaded once into WHEEL_CACHE
# and linked into wheels/. Built with the extension tool of PY_VERSION's bpy (5.0's and 5.2's
# give the same zips). Another platform: add it and its wheel file names to the manifest;
# nothing else changes.
WHEEL_CACHE ?= $(CACHE)/wheels
extension: $(STAMP)
	$(PY) .ci/build_extension.py --output-dir dist --cache $(WHEEL_CACHE)

clean:
	rm -rf build dist wheels
