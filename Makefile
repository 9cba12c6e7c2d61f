# hybridgen: every target sets up .venv itself on a fresh machine (python3 with venv, a C
# compiler and make are all it assumes).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: setup codegen test lint demo bench cortex-m7 fuzz clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[dev,bench,view,sweep]'
	touch $@

# Generate every task into generated/<name>/ (stale folders of removed tasks are deleted),
# rewrite the docs' tables that quote the manifests (derive/docs_tables.py), then build and run
# the embedding example against the result.
codegen: $(STAMP)
	rm -rf generated.tmp generated.old
	$(PY) -m hybridgen codegen tasks/*.toml --out generated.tmp
	if [ -d generated ]; then mv generated generated.old; fi
	mv generated.tmp generated && rm -rf generated.old
	$(PY) -m hybridgen.derive.docs_tables
	$(MAKE) -C examples/embed run

test: $(STAMP)
	$(PY) -m pytest tests

lint: $(STAMP)
	$(PY) -m ruff check derive runtime tests bench
	$(PY) -m mypy

demo: $(STAMP)
	$(PY) -m hybridgen demo --out demo

# Times the generated C against Pinocchio's C++ (bench/run.py); writes bench/results.json and
# bench/scaling.png and exits 1 if a target of docs/performance.md is missed.
bench: $(STAMP)
	$(PY) bench/run.py

# Every fused tick of generated/ cross-compiled for a Cortex-M7 (double and single precision) and
# run under qemu-system-arm on the bench's 256 records against the host (bench/cortex_m7.py);
# rewrites docs/performance.md's "Cortex-M7" section, exits 1 if a tick differs from the host's
# beyond its bound. Needs gcc-arm-none-eabi libnewlib-arm-none-eabi qemu-system-arm (Debian).
cortex-m7: $(STAMP)
	$(PY) bench/cortex_m7.py --single --docs

# The full fuzz campaign over the generated C under ASan/UBSan (tests/fuzz.py): every function
# of every task, 20000 rows per input class; the suite runs a bounded slice (tests/test_fuzz.py).
fuzz: $(STAMP)
	$(PY) tests/fuzz.py

clean:
	rm -rf $(VENV) generated.tmp generated.old demo examples/embed/build bench/build build/fuzz \
	  examples/cortex_m7/build
