# The two commands of the README:  make demo  and  make test.
# Each creates $(VENV) with python3.11 when it is missing and installs the exact pins of
# requirements.txt (again whenever requirements.txt changes), then runs.
PYTHON ?= python3.11
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.gaip-requirements

.PHONY: demo test build venv clean

venv: $(STAMP)

$(STAMP): requirements.txt
	@bash scripts/ensure_system_libs.sh
	@if [ ! -x "$(PY)" ]; then \
	  command -v $(PYTHON) >/dev/null || { echo "$(PYTHON) not found: install Python 3.11 (Blender 4.2-5.0 and bpy 5.0.1 need it)"; exit 1; }; \
	  echo "creating $(VENV) with $(PYTHON)"; $(PYTHON) -m venv $(VENV); \
	fi
	$(PY) -m pip install --quiet -r requirements.txt
	@cp requirements.txt $(STAMP)

build: $(STAMP)
	$(PY) scripts/build_extension.py --output-dir dist

demo: build
	$(PY) scripts/demo.py --dist dist --out out/demo.blend

test: $(STAMP)
	$(PY) -m pytest

clean:
	rm -rf dist out
