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
	@# PyClaw (compared against in fv_throughput) builds from source with gfortran
	@# (Debian: apt-get install gfortran); without it the benchmark says it skipped PyClaw.
	@if ! $(BIN)/python -c "import clawpack.pyclaw" 2>/dev/null; then \
	  if command -v gfortran >/dev/null; then \
	    echo "building PyClaw (clawpack 5.14.0) with gfortran, a few minutes once"; \
	    $(BIN)/python -m pip install --quiet --disable-pip-version-check clawpack==5.14.0 || \
	      echo "note: the clawpack build failed; fv_throughput runs without the PyClaw comparison"; \
	  else echo "note: gfortran not found (apt-get install gfortran); fv_throughput runs without PyClaw"; fi; \
	fi
	@# the scripts (benchmarks/ also holds their helper modules, which have no __main__)
	@for b in $$(grep -l '^if __name__ == "__main__":' benchmarks/*.py); do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean-venv:
	rm -rf $(VENV)
