# Set-up and the main job. `make run` and `make test` work on a fresh clone.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
OUT ?= results

.PHONY: run test bench fuzz install install-test browser wheel clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@ $(VENV)/.installed

install: $(VENV)/.installed
install-test: $(VENV)/.installed-test

run: install
	MPLBACKEND=Agg $(BIN)/anklerehab run --out $(OUT)

# the studio's browser tests need Debian's chromium and chromedriver (installed here when missing)
browser:
	sh tests/install_browser.sh

test: install-test browser
	MPLBACKEND=Agg $(BIN)/python -m pytest -n 2 --dist worksteal -q

.PHONY: docs
docs: install-test
	MPLBACKEND=Agg $(BIN)/sphinx-build -W --keep-going -b html docs docs/_build/html

bench: install
	MPLBACKEND=Agg $(BIN)/python -m bench

# the long fuzz campaign over the file loaders (bench/fuzz.py): crashes by exception type, exit 1 if any
FUZZ_CASES ?= 120000
fuzz: install
	MPLBACKEND=Agg $(BIN)/python -m bench.fuzz --cases $(FUZZ_CASES)

# the installable package, default data included (dist/anklerehab-<version>-py3-none-any.whl)
wheel: | $(BIN)/python
	$(BIN)/pip wheel --quiet --no-deps -w dist .

clean:
	rm -rf $(VENV) $(OUT) build dist
