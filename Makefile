# flmgen -- make demo | make test | make generate | make bench
# Every target creates or reuses the virtual environment .venv.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
DEMO   := results
FRESH  := .cache/generated-check

export OPENBLAS_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: all venv generate check-generated test lint demo bench install-check clean

all: test

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

# The models committed under generated/, one `flmgen derive` argument list each.
MODELS := "--modes 2 --name flm2" "--modes 2 --shapes hub-exact --name flm2_hub"

generate: $(STAMP)
	@for args in $(MODELS); do $(BIN)/flmgen derive -q $$args || exit 1; done

# Regenerate every committed model into a scratch folder and compare byte for byte.
check-generated: $(STAMP)
	rm -rf $(FRESH) && mkdir -p $(FRESH)
	@for args in $(MODELS); do $(BIN)/flmgen derive -q --force $$args --out $(FRESH) >/dev/null || exit 1; done
	@diff -r -x __pycache__ generated $(FRESH) >/dev/null || { \
	  echo "generated/ is stale: run 'make generate' and commit the result" >&2; \
	  diff -r -q -x __pycache__ generated $(FRESH) >&2; exit 1; }
	@echo "generated/ is fresh"

test: $(STAMP) check-generated
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check .

# The paper's Section 6 scenario on the derived default model (reference path:
# NumPy model, continuous loop for sdre, 10 kHz sampled loop with the filters),
# the same on the compiled fast path, the audit of the paper's printed model, and
# the printed model side by side with the derived one.
demo: $(STAMP)
	mkdir -p $(DEMO)
	$(BIN)/flmgen derive --modes 2
	$(BIN)/flmgen check --model flm2 | tee $(DEMO)/check-flm2.txt
	$(BIN)/flmgen simulate --case all --out $(DEMO)/paper-scenario
	$(BIN)/flmgen simulate --case all --backend c --solver fast --out $(DEMO)/paper-scenario-c
	$(BIN)/flmgen audit-paper > $(DEMO)/audit-paper.txt && $(BIN)/flmgen audit-paper --json > $(DEMO)/audit-paper.json
	@tail -n 1 $(DEMO)/audit-paper.txt
	$(BIN)/flmgen compare-paper --out $(DEMO)/paper-vs-derived
	@echo "demo outputs are in $(DEMO)/: paper-scenario/ (figures 2-8, CSV, metrics.json), paper-scenario-c/,"
	@echo "  audit-paper.txt/.json, paper-vs-derived/ (overlaid figures, metrics), check-flm2.txt"

bench: $(STAMP)
	$(BIN)/python bench/run.py

# A non-editable install into a fresh venv must find its templates and data.
install-check:
	rm -rf .cache/install-check && $(PYTHON) -m venv .cache/install-check/venv
	.cache/install-check/venv/bin/python -m pip install -q .
	cd .cache/install-check && venv/bin/flmgen derive --modes 1 --out gen -q && \
	  venv/bin/python -c "import sys; sys.path.insert(0, 'gen/flm1'); import flm1; print('installed flmgen OK:', flm1.NATURAL_FREQUENCIES_HZ)"

clean:
	rm -rf .cache $(DEMO) build *.egg-info
