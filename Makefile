# Two entry points that set everything up on a fresh machine with only Python:
#   make run    install, then run the default scene runs/quickstart.toml
#   make test   install with the test extras, then run the tests
# and, once installed:
#   make test-fast  the tests without the slow ones (subprocesses, FD reference)
#   make docs       regenerate the tables in docs/*.md from validation/results/*.csv
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test test-fast docs install clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

# The CF checker of the tests needs the udunits2 C library: installed where we are root
# with apt-get (Debian's libudunits2-0); elsewhere its test is skipped with the reason.
UDUNITS := if ! ldconfig -p 2>/dev/null | grep -q libudunits2 && [ "$$(id -u)" = 0 ] \
	&& command -v apt-get >/dev/null; then apt-get install -y -qq libudunits2-0 >/dev/null \
	2>&1 || { apt-get update -qq >/dev/null 2>&1 && apt-get install -y -qq libudunits2-0 \
	>/dev/null 2>&1; } || echo "libudunits2 not installed: the CF checker test will skip"; fi

$(STAMP): $(PY) setup.cfg pyproject.toml
	$(PY) -m pip install --quiet -e ".[test,all]"
	@$(UDUNITS)
	touch $(STAMP)

install: $(STAMP)

run: $(STAMP)
	$(PY) -m spectralcells run runs/quickstart.toml --out out/quickstart.nc --force

test: $(STAMP)
	$(PY) -m pytest -q

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

docs: $(STAMP)
	$(PY) docs/make_tables.py

clean:
	rm -rf $(VENV) out build *.egg-info

# Validation (issue 3), stability study (issue 6) and benchmark (issue 5).
.PHONY: validate-quick validate stability bench
validate-quick: $(STAMP)
	$(PY) validation/speed_vs_error.py --quick

validate: $(STAMP)
	$(PY) validation/speed_vs_error.py

# the velocity couplings side by side (validation/STABILITY.md); hours on two cores
CASES = paper,discs-R,active,thin
stability: $(STAMP)
	$(PY) validation/stability.py --quick --coupling implicit --cases $(CASES)
	$(PY) validation/stability.py --coupling implicit --cases $(CASES),movie
	$(PY) validation/stability.py --coupling implicit --cases long --long-size full --long-dt 1.0
	$(PY) validation/stability.py --quick --cases $(CASES)
	$(PY) validation/stability.py --cases $(CASES)
	$(PY) validation/stability.py --cases movie --tag _movie --schemes sbdf1 --movie-rungs 3
	$(PY) validation/stability.py --quick --cases shipped,stabilisation
	$(PY) validation/stability.py --coupling implicit --window 24 --cases $(CASES),movie --movie-rungs 6
	$(PY) validation/plot_coupling.py

stability-quick: $(STAMP)
	$(PY) validation/stability.py --quick --coupling implicit --cases $(CASES)
	$(PY) validation/stability.py --quick --cases $(CASES),shipped

bench: $(STAMP)
	$(PY) -m spectralcells bench --csv validation/results/bench.csv
	$(PY) validation/throughput.py
	$(PY) validation/throughput.py --windows 20,24,32,40 --schemes sbdf1,sbdf2 \
	    --dts 0.5,1.0,1.25 --csv validation/results/throughput_windows.csv
	$(PY) validation/windows.py
