# isoride: `make demo` runs the paper's analysis and report; `make test` runs the default tests, `make test-all` every test (CI).
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp

.PHONY: venv derive check-generated test test-all demo bench bench-update clean example calibrate browser

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[all]'
	touch $@

venv: $(STAMP)

## Regenerate the equations, kernels and the paper check from the configs.
derive: $(STAMP)
	$(PY) -m isoride.derive
	$(VENV)/bin/isoride check-paper --out docs/paper-check.md
	$(PY) -m isoride.core.specdoc --out docs/parameters.md

## Fail when generated/ differs from a fresh derivation.
check-generated: $(STAMP)
	$(PY) -m isoride.derive --check
	$(PY) -m isoride.core.specdoc --out docs/parameters.md --check

## Headless Chromium for the report's browser test (tests/test_report.py).
browser:
	@if [ ! -x /usr/bin/chromium ]; then \
	    if [ "$$(id -u)" = 0 ]; then \
	        apt-get update -qq && apt-get install -y --no-install-recommends chromium; \
	    else \
	        echo "the report's browser test needs Chromium: run 'apt-get install -y --no-install-recommends chromium' as root"; \
	    fi; \
	fi

## The default suite: every test but those marked slow (extra C builds, SymPy derivations, the report).
test: $(STAMP)
	$(PY) -m pytest -n auto --dist loadgroup -m "not slow"

## Every test, as CI runs it (the report's browser test needs Chromium: `make browser`).
test-all: $(STAMP) browser
	$(PY) -m pytest -n auto --dist loadgroup

## The main job: the paper's model analysed, with figures and an HTML report in report/.
demo: $(STAMP)
	$(VENV)/bin/isoride report kaul2019 --targets paper-table1 --out report

## The benchmarks; results in build/bench/results.json (PSD routes), build/bench/optimize.json
## (layout studies: batched designs/s, exact-gradient polish), build/bench/robust.json (Monte
## Carlo samples/s, direct and low-rank paths, with DGEMM), build/bench/mounts.json (the C
## transfer route with frequency-dependent mounts beside Kelvin-Voigt) and build/bench/events.json
## (load cases: the batched C integrator beside Python and SciPy, a generation with an excursion
## constraint); the committed tree stays clean.
bench: $(STAMP)
	$(PY) bench/run.py --out build/bench/results.json
	$(PY) bench/optimize.py --out build/bench/optimize.json
	$(PY) bench/robust.py --out build/bench/robust.json
	$(PY) bench/mounts.py --out build/bench/mounts.json
	$(PY) bench/events.py --out build/bench/events.json

## The benchmarks, rewriting the committed bench/results.json and bench/optimize.json, then the
## figures of README.md and docs/optimization.md from them.
bench-update: $(STAMP)
	$(PY) bench/run.py --out bench/results.json
	$(PY) bench/optimize.py --out bench/optimize.json
	$(PY) bench/docs_numbers.py

## The stand-alone C example: parameters from the shipped config, then one cc command.
example: $(STAMP)
	$(PY) examples/c/params_header.py kaul2019 --out build/example/model_params.h
	cc -std=c99 -O2 -Icsrc -Igenerated -Ibuild/example -o build/example/demo examples/c/demo.c generated/paper_iso2.c -lm
	./build/example/demo

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache report

## Identify the paper's unstated parameters from its Table 1 (rewrites models/kaul2019*.toml).
FREE := c_f,c_r,c_tf,c_tr,iso1_cx=iso2_cx,iso1_cy,iso2_cy,c_sa,k_sa,alpha_sa
calibrate: $(STAMP)
	$(VENV)/bin/isoride calibrate kaul2019 --targets paper-table1 \
	    --free $(FREE) --out models/kaul2019.toml --rigid-twin models/kaul2019-rigid.toml
	$(VENV)/bin/isoride reproduce kaul2019 --out docs/reproduction.md
