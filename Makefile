# Every target sets itself up: .venv is created from the pinned requirements
# on first use and reused afterwards.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.granflow-installed

.PHONY: demo test bench clean-venv

$(STAMP): requirements.txt pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt -e '.[test,cluster]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/granflow demo --out demo-output

test: $(STAMP)
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	@# PyClaw (compared against in fv_throughput) builds from source with gfortran.
	@$(BIN)/python -c "import clawpack.pyclaw" 2>/dev/null || \
	  { command -v gfortran >/dev/null && $(BIN)/python -m pip install --quiet clawpack==5.14.0; } || \
	  echo "note: gfortran not found; fv_throughput runs without the PyClaw comparison"
	@for b in benchmarks/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean-venv:
	rm -rf $(VENV)
