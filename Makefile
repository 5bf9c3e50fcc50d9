# ProcAge developer commands. `make test` and `make demo` set up everything they need from scratch.
PY ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
VENV_NP2 := .venv-np2
BPY_VERSION ?= 5.0.1
STAMP := $(VENV)/.procage-deps
STAMP_NP2 := $(VENV_NP2)/.procage-deps
VENV_42 := .venv-42
BPY_LTS ?= 4.2.23
STAMP_42 := $(VENV_42)/.procage-deps
PYTEST_FLAGS ?= -q

.PHONY: test test-core test-blender test-blender-42 test-real demo assets bench lint venv venv-np2 venv-42 dist clean

venv: $(STAMP)
$(STAMP):
	$(PY) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip
	$(VPY) -m pip install --quiet "bpy==$(BPY_VERSION)" pytest hypothesis ruff "dask[distributed]" "bokeh>=3.1"
	touch $(STAMP)

venv-np2: $(STAMP_NP2)
$(STAMP_NP2):
	$(PY) -m venv $(VENV_NP2)
	$(VENV_NP2)/bin/python -m pip install --quiet --upgrade pip
	$(VENV_NP2)/bin/python -m pip install --quiet "numpy>=2" pytest hypothesis
	touch $(STAMP_NP2)

venv-42: $(STAMP_42)
$(STAMP_42):
	$(PY) -m venv $(VENV_42)
	$(VENV_42)/bin/python -m pip install --quiet --upgrade pip
	$(VENV_42)/bin/python -m pip install --quiet "bpy==$(BPY_LTS)" pytest hypothesis
	touch $(STAMP_42)

# Everything on bpy 5.0.1 (numpy 1.26), the core again on numpy 2.x, the Blender tier on 4.2 LTS.
test: venv venv-np2 venv-42
	$(VPY) -m pytest $(PYTEST_FLAGS) tests
	$(VENV_NP2)/bin/python -m pytest $(PYTEST_FLAGS) tests/core
	$(VENV_42)/bin/python -m pytest $(PYTEST_FLAGS) tests/blender

test-blender-42: venv-42
	$(VENV_42)/bin/python -m pytest $(PYTEST_FLAGS) tests/blender

test-core: venv
	$(VPY) -m pytest $(PYTEST_FLAGS) tests/core

test-blender: venv
	$(VPY) -m pytest $(PYTEST_FLAGS) tests/blender

# A real Blender binary (../shared/tools/real-blender's Debian root, or blender on PATH): extension commands, the
# README's blender -b commands verbatim, the UI drawn and screenshotted (IMAGES=1 copies them into docs/images).
# Not part of `make test`; skipped where no real Blender is found.
test-real:
	bash tests/real/run.sh

demo: venv
	$(VPY) -m pip install --quiet matplotlib
	$(VPY) procage_addon/batch.py --demo out
	$(VPY) procage_addon/batch.py --demo out/weathering_marks --scenario weathering_marks

# The building and scenario presets as a Blender asset library with rendered thumbnails: out/assets/procage_presets.blend
# (add out/assets in Preferences > File Paths > Asset Libraries).
assets: venv
	$(VPY) procage_addon/batch.py --assets out/assets

bench: venv
	$(VPY) -m pip install --quiet embreex matplotlib
	$(VPY) tests/bench/run.py --out out/bench.json

lint: venv
	$(VENV)/bin/ruff check .

dist: venv
	mkdir -p dist
	$(VPY) "$$(find $(VENV) -path '*bl_pkg/cli/blender_ext.py' | head -n1)" build --source-dir . --output-dir dist
	$(VPY) "$$(find $(VENV) -path '*bl_pkg/cli/blender_ext.py' | head -n1)" validate dist/procage-0.1.0.zip

clean:
	rm -rf out dist .pytest_cache
