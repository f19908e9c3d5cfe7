# The two commands of the README:  make demo  and  make test.
# Each creates $(VENV) with python3.11 when it is missing and installs the exact pins of
# requirements.txt (again whenever requirements.txt changes), then runs.
PYTHON ?= python3.11
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.gaip-requirements

.PHONY: demo test build venv venv42 venv45 clean

venv: $(STAMP)

$(STAMP): requirements.txt pyproject.toml
	@bash scripts/ensure_system_libs.sh
	@if [ ! -x "$(PY)" ]; then \
	  command -v $(PYTHON) >/dev/null || { echo "$(PYTHON) not found: install Python 3.11 (Blender 4.2-5.0 and bpy 5.0.1 need it)"; exit 1; }; \
	  echo "creating $(VENV) with $(PYTHON)"; $(PYTHON) -m venv $(VENV); \
	fi
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps -e .  # the repository root as package gaip_mocap (pyproject.toml)
	@cp requirements.txt $(STAMP)

# Blender LTS checks: a venv per LTS release with its bpy (~1 GB each); tests/blender/test_blender_lts.py
# runs the keyframing, pose, retarget, mannequin and bake checks under each one that exists (~10 s each).
VENV42 ?= .venv42
VENV45 ?= .venv45
LTS_PKGS = numpy==1.26.4 onnxruntime==1.32.0 pyserial==3.5 pytest==9.2.0 hypothesis==6.173.2
venv42: $(VENV42)/.gaip-bpy42
venv45: $(VENV45)/.gaip-bpy45

$(VENV42)/.gaip-bpy42: pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "$(PYTHON) not found: bpy 4.2 needs Python 3.11"; exit 1; }
	@[ -x "$(VENV42)/bin/python" ] || $(PYTHON) -m venv $(VENV42)
	$(VENV42)/bin/python -m pip install --quiet bpy==4.2.23 $(LTS_PKGS)
	$(VENV42)/bin/python -m pip install --quiet --no-deps -e .
	@touch $@

$(VENV45)/.gaip-bpy45: pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "$(PYTHON) not found: bpy 4.5 needs Python 3.11"; exit 1; }
	@[ -x "$(VENV45)/bin/python" ] || $(PYTHON) -m venv $(VENV45)
	$(VENV45)/bin/python -m pip install --quiet bpy==4.5.15 $(LTS_PKGS)
	$(VENV45)/bin/python -m pip install --quiet --no-deps -e .
	@touch $@

build: $(STAMP)
	$(PY) scripts/build_extension.py --output-dir dist

demo: build
	$(PY) scripts/demo.py --dist dist --out out/demo.blend

# The suite includes the Blender 4.2 and 4.5 LTS checks, so `make test` also prepares their venvs.
test: $(STAMP) venv42 venv45
	$(PY) -m pytest

clean:
	rm -rf dist out
