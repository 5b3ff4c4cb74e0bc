# The two quick-start commands. Each creates .venv (with the package and its test extra, and
# the exact solver's compiled period loop) when it is missing or older than pyproject.toml, then runs.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.hbtool-installed
OUT    ?= results

.PHONY: run test env clean

env: $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/python -c 'from hbtool.solvers.piecewise.flow import compile_kernel as c; print(f"exact solver compiled in {c():.0f} s")'
	touch $(STAMP)

# The solvers factorise many small dense matrices: BLAS threads only add overhead on small cores.
THREADS := OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 MKL_NUM_THREADS=1

run: $(STAMP)
	MPLBACKEND=Agg $(THREADS) $(BIN)/hbtool run --out $(OUT)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	MPLBACKEND=Agg $(THREADS) $(BIN)/python -m pytest -q

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
