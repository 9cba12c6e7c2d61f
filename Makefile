# hybridgen: every target sets up .venv itself on a fresh machine (python3 with venv, a C
# compiler and make are all it assumes).
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: setup codegen test lint demo bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -e '.[dev]'
	touch $@

# Generate every task into generated/<name>/ (stale folders of removed tasks are deleted),
# then build and run the embedding example against the result.
codegen: $(STAMP)
	rm -rf generated.tmp
	$(PY) -m hybridgen codegen tasks/*.toml --out generated.tmp
	rm -rf generated && mv generated.tmp generated
	$(MAKE) -C examples/embed run

test: $(STAMP)
	$(PY) -m pytest tests

lint: $(STAMP)
	$(PY) -m ruff check derive runtime tests
	$(PY) -m mypy

demo: $(STAMP)
	$(PY) -m hybridgen demo --out demo

bench: $(STAMP)
	@echo "make bench: the C timing harness lands with the performance issue (issue 5)"; exit 2

clean:
	rm -rf $(VENV) generated.tmp demo examples/embed/build
