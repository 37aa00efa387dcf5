# Two commands do all set-up: `make demo` (convert + render the sample) and `make test`.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
# Wheel downloads (bpy is 374 MB) are cached here and reused by every later run and by CI.
export PIP_CACHE_DIR ?= $(HOME)/.cache/label-volumes/pip
STAMP := $(VENV)/.installed

.PHONY: demo test lint format bench extension clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade "pip>=24" "setuptools>=68"
	$(PY) -m pip install --quiet -e ".[blender,dev]"
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/label-volumes convert data/sample_labels.mha --colors data/sample_colors.txt -o build/demo/atlas --force
	$(VENV)/bin/label-volumes render build/demo/atlas -o build/demo/sample.png --size 512 512 \
		--clip-plane -12.8 2.8 48.8 0 1 0
	@echo "demo picture: build/demo/sample.png"

test: $(STAMP)
	$(PY) -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(PY) benchmarks/convert.py

# Blender extension zips, one per platform in blender_manifest.toml (linux-x64, windows-x64,
# macos-arm64): dist/label_volumes-<version>-<platform>.zip. The vtk wheels (80-140 MB each,
# the version installed in .venv) are downloaded once into WHEEL_CACHE and linked into wheels/.
# Another platform: add it and its vtk wheel file name to the manifest; nothing else changes.
WHEEL_CACHE ?= $(HOME)/.cache/label-volumes/wheels
extension: $(STAMP)
	$(PY) .ci/build_extension.py --output-dir dist --cache $(WHEEL_CACHE)

clean:
	rm -rf build dist wheels
