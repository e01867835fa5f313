# flmgen -- make demo | make test | make generate | make bench | make docs
# Every target creates or reuses the virtual environment .venv.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
CORE   := $(VENV)/.core-stamp
DEMO   := results
FRESH  := .cache/generated-check

export OPENBLAS_NUM_THREADS ?= 1
export MPLBACKEND ?= Agg

.PHONY: all venv generate check-generated test test-kernels lint demo spinup bench docs install-check clean

all: test

# Two stamps: the core dependencies (enough for derive, simulate and the demo) and, on top, the test
# extra (pytest, hypothesis, ruff, python-control, fmpy, dask) for the targets that need it.
$(CORE): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e .
	touch $(CORE)

$(STAMP): $(CORE)
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

# The models committed under generated/, one `flmgen derive` argument list each.
MODELS := "--modes 2 --name flm2" "--modes 2 --shapes hub-exact --name flm2_hub" "--params examples/arm2.toml --modes 2 --name arm2"

generate: $(CORE)
	@for args in $(MODELS); do $(BIN)/flmgen derive -q $$args || exit 1; done

# Regenerate every committed model into a scratch folder and compare byte for byte.
check-generated: $(CORE)
	rm -rf $(FRESH) && mkdir -p $(FRESH)
	@for args in $(MODELS); do $(BIN)/flmgen derive -q --force $$args --out $(FRESH) >/dev/null || exit 1; done
	@diff -r -x __pycache__ generated $(FRESH) >/dev/null || { \
	  echo "generated/ is stale: run 'make generate' and commit the result" >&2; \
	  diff -r -q -x __pycache__ generated $(FRESH) >&2; exit 1; }
	@echo "generated/ is fresh"

# the freshness of generated/ is one of the tests (tests/derive/emit/test_generated.py)
# JOBS pytest worker processes (pytest-xdist; JOBS=0 runs in this process)
JOBS ?= auto
test: $(STAMP)
	$(BIN)/python -m pytest -q -n $(JOBS)

# The numerically sensitive tests (marker `numerics`) once per OpenBLAS kernel in KERNELS,
# forced with OPENBLAS_CORETYPE instead of the one OpenBLAS picks for this CPU: each kernel
# rounds differently, so a tolerance that holds only by one machine's rounding fails here.
# OPENBLAS_CORETYPE needs a DYNAMIC_ARCH OpenBLAS (numpy's and scipy's wheels are one); the
# kernels are x86-64 ones and need the instructions listed below. A kernel this CPU cannot
# run, another architecture, or a BLAS that ignores the variable is skipped with a message.
# (Do not set OPENBLAS_VERBOSE: its "Core: ..." line on stderr breaks the CLI tests.)
KERNELS ?= Haswell Prescott
BLAS_ARCH = $(BIN)/python -c "import numpy, scipy.linalg; from threadpoolctl import threadpool_info as t; \
  print(' '.join(sorted({i.get('architecture', '?') for i in t() if i.get('internal_api') == 'openblas'})) or 'none')"
test-kernels: $(STAMP)
	@if [ "$$(uname -m)" != x86_64 ]; then \
	  echo "test-kernels: skipped: $(KERNELS) are x86-64 OpenBLAS kernels, this machine is $$(uname -m)"; exit 0; fi; \
	default=$$(env -u OPENBLAS_CORETYPE $(BLAS_ARCH)) || exit 1; \
	if [ "$$default" = none ]; then echo "test-kernels: skipped: numpy and scipy do not use OpenBLAS"; exit 0; fi; \
	for k in $(KERNELS); do \
	  case $$k in \
	    Prescott) need=""; shows="Katmai Prescott";; \
	    Nehalem) need="sse4_2"; shows=Nehalem;; \
	    Sandybridge) need="avx"; shows=Sandybridge;; \
	    Haswell) need="avx2 fma"; shows=Haswell;; \
	    Zen) need="avx2 fma"; shows="Zen Haswell";; \
	    SkylakeX) need="avx2 fma avx512f avx512bw avx512vl avx512dq avx512cd"; shows=SkylakeX;; \
	    *) echo "test-kernels: unknown kernel $$k (Prescott Nehalem Sandybridge Haswell Zen SkylakeX)" >&2; exit 2;; \
	  esac; \
	  missing=""; for f in $$need; do grep -qw $$f /proc/cpuinfo || missing="$$missing $$f"; done; \
	  if [ -n "$$missing" ]; then echo "test-kernels: skipped $$k: this CPU lacks$$missing"; continue; fi; \
	  got=$$(OPENBLAS_CORETYPE=$$k $(BLAS_ARCH)) || exit 1; \
	  ok=""; for n in $$shows; do case " $$got " in *" $$n "*) ok=1;; esac; done; \
	  if [ -z "$$ok" ]; then \
	    echo "test-kernels: skipped $$k: OpenBLAS ignores OPENBLAS_CORETYPE (reports $$got; not a DYNAMIC_ARCH build?)"; \
	    continue; fi; \
	  echo "== numerics tests under the OpenBLAS kernel $$k (reported: $$got; this machine's default: $$default)"; \
	  OPENBLAS_CORETYPE=$$k $(BIN)/python -m pytest -q -n $(JOBS) -m numerics || exit 1; \
	done

lint: $(STAMP)
	$(BIN)/ruff check .

# The paper's Section 6 scenario on the derived default model, every case in the
# compiled closed loop (C model, C CARE, 10 kHz sampled loop with the filters);
# two cross-checks against the Python reference path (the kf-full case for 0.1 s
# in the Python sampled loop with scipy's CARE: same loop, same noise, must agree
# to 1e-6; the sdre case for 8 s in the continuous LSODA loop: differs by the
# 10 kHz zero-order hold, below 1e-2); the audit of the paper's printed model;
# the printed model side by side with the derived one (both compiled); an
# animation of the arm and the mode-shape figure; the two-link chain arm2 and
# examples/vertical2.toml (the same arm in a vertical plane, foreshortening),
# each a step on both joints in the compiled loop.
REF := $(DEMO)/reference-check
demo: $(CORE)
	mkdir -p $(DEMO)
	$(BIN)/flmgen derive --modes 2
	$(BIN)/flmgen check --model flm2 | tee $(DEMO)/check-flm2.txt
	$(BIN)/flmgen simulate --case all --backend c --solver fast --out $(DEMO)/paper-scenario
	$(BIN)/flmgen animate $(DEMO)/paper-scenario --duration 3 --fps 10 --out $(DEMO)/arm-paper-scenario.gif
	$(BIN)/flmgen modes --model flm2 --model flm2_hub --out $(DEMO)/modes.png > $(DEMO)/modes.txt
	mkdir -p $(REF)
	$(BIN)/flmgen simulate --case kf-full --loop sampled --solver scipy --duration 0.1 --no-figures -q \
	  --out $(REF)/kf-full-python-sampled > /dev/null
	$(BIN)/flmgen simulate --case sdre --loop continuous --no-figures -q --out $(REF)/sdre-continuous > /dev/null
	$(BIN)/python -m flmgen.sim.crosscheck $(REF)/kf-full-python-sampled/kf-full.csv $(DEMO)/paper-scenario/kf-full.csv \
	  --tol 1e-6 | tee $(REF)/kf-full.txt | tail -n 1
	$(BIN)/python -m flmgen.sim.crosscheck $(REF)/sdre-continuous/sdre.csv $(DEMO)/paper-scenario/sdre.csv \
	  --tol 1e-2 | tee $(REF)/sdre.txt | tail -n 1
	$(BIN)/flmgen audit-paper > $(DEMO)/audit-paper.txt && $(BIN)/flmgen audit-paper --json > $(DEMO)/audit-paper.json
	@tail -n 1 $(DEMO)/audit-paper.txt
	$(BIN)/flmgen compare-paper --backend c --solver fast --out $(DEMO)/paper-vs-derived
	$(BIN)/flmgen simulate --model arm2 --reference 1.57,-0.785 --case sdre --backend c --solver fast \
	  --out $(DEMO)/arm2-scenario
	$(BIN)/flmgen animate $(DEMO)/arm2-scenario --duration 3 --fps 10 --out $(DEMO)/arm2-scenario.gif
	$(BIN)/flmgen derive -q --params examples/vertical2.toml --modes 1 --name vertical2 --out $(DEMO)/models
	$(BIN)/flmgen simulate --model $(DEMO)/models/vertical2 --reference 1.0,0.5 --case sdre --backend c --solver fast \
	  --duration 12 --weights examples/vertical2_weights.toml --out $(DEMO)/vertical2-scenario
	$(BIN)/flmgen animate $(DEMO)/vertical2-scenario --duration 4 --fps 10 --out $(DEMO)/vertical2-scenario.gif
	$(MAKE) --no-print-directory spinup
	@echo "demo outputs are in $(DEMO)/: paper-scenario/ (figures 2-8, CSV, metrics.json; compiled path),"
	@echo "  reference-check/ (Python reference runs and their differences to the compiled ones),"
	@echo "  audit-paper.txt/.json, paper-vs-derived/ (overlaid figures, metrics), check-flm2.txt,"
	@echo "  arm-paper-scenario.gif (3 s of the sdre case), modes.png / modes.txt (mode shapes and frequencies),"
	@echo "  arm2-scenario/ (the two-link chain generated/arm2, a step on each joint, compiled path),"
	@echo "  arm2-scenario.gif (3 s of it), vertical2-scenario/ (examples/vertical2.toml: the two-link arm in a"
	@echo "  vertical plane with foreshortening, one mode per link, derived into models/, a step to 1.0, 0.5 rad,"
	@echo "  compiled path), vertical2-scenario.gif (4 s of it), spinup.png (the spin-up benchmark with and"
	@echo "  without foreshortening, examples/spinup.py) and spinup-prescribed/ (flmgen simulate --motion on it)"

# The spin-up of Kane, Ryan and Banerjee (examples/spinup.toml, two modes; a few seconds): the tip
# deflection with and without foreshortening (results/spinup.png), and the same prescribed motion through
# the command line (results/spinup-prescribed/: prescribed.csv, run.json, prescribed.png).
spinup: $(CORE)
	mkdir -p $(DEMO)
	$(BIN)/python examples/spinup.py $(DEMO)
	$(BIN)/flmgen derive -q --params examples/spinup.toml --modes 2 --name spinup --out $(DEMO)/models
	$(BIN)/flmgen simulate --model $(DEMO)/models/spinup --motion spinup:rate=6,ramp=15 --duration 20 -q \
	  --out $(DEMO)/spinup-prescribed

bench: $(STAMP)
	$(BIN)/python bench/run.py

# The Sphinx site (docs/) into docs/_build/html, warnings as errors; the gallery (docs/gallery/) is executed,
# its derived models cached in .cache/docs-models; then every link inside the site is checked. The docs extra
# is installed into .venv for this target only.
DOCSTAMP := $(VENV)/.docs-stamp
$(DOCSTAMP): $(STAMP)
	$(BIN)/python -m pip install -q -e '.[test,docs]'
	touch $(DOCSTAMP)

docs: $(DOCSTAMP)
	$(BIN)/sphinx-build -W --keep-going -q -b html docs docs/_build/html
	$(BIN)/python docs/check_links.py docs/_build/html

# A wheel and an sdist (python -m build, in a venv of its own), then the wheel installed into a fresh venv
# must find its templates and data: flmgen --version, a derivation, the generated module imported and run
# from Python, and a short closed loop on it.
IC := .cache/install-check
install-check:
	rm -rf $(IC) && $(PYTHON) -m venv $(IC)/build-venv
	$(IC)/build-venv/bin/python -m pip install -q build
	$(IC)/build-venv/bin/python -m build -q --outdir $(IC)/dist . > /dev/null
	@ls $(IC)/dist/flmgen-*.whl $(IC)/dist/flmgen-*.tar.gz
	$(PYTHON) -m venv $(IC)/venv
	$(IC)/venv/bin/python -m pip install -q $(IC)/dist/flmgen-*.whl
	cd $(IC) && venv/bin/flmgen --version && venv/bin/flmgen derive --modes 1 --out gen -q && \
	  venv/bin/python -c "import sys; sys.path.insert(0, 'gen/flm1'); import flm1, numpy as np; \
	    x = np.array([0.0, 0.0, 1e-3, 0.0]); print('installed flmgen OK:', flm1.NATURAL_FREQUENCIES_HZ, flm1.f(x, [0.1]))" && \
	  venv/bin/flmgen simulate --model gen/flm1 --case sdre --duration 0.5 --no-figures -q --out sim > /dev/null && \
	  echo "installed flmgen OK: flmgen simulate on gen/flm1 wrote $$(ls sim | tr '\n' ' ')"

clean:
	rm -rf .cache $(DEMO) build *.egg-info docs/_build docs/auto_examples docs/sg_execution_times.rst
