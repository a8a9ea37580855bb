#!/bin/sh
# The full-size sweeps still to finish, in the order issue 11 asks for them, one after
# another on --workers 2 (both cores of one machine; --scheduler ADDRESS for more).
# Each sweep skips its finished runs (recorded in its committed CSV, runs/results/), and
# continues an interrupted one from its checkpoint if the run directory is still there,
# so this can be stopped at any point and started again, here or on a fresh machine.
# After a sweep: .venv/bin/python runs/make_results.py, then commit runs/results/*.csv,
# runs/RESULTS.md and runs/figures/. Costs: runs/RESULTS.md, "Not yet at full size".
#   sh runs/sweeps/run_full.sh [extra spectralcells sweep options]
set -e
PY=${PY:-.venv/bin/python}
mkdir -p out/logs
for s in alpha_line_zeta0.005 fig2c_local zeta_line_rules fig2d_local \
         fig2c_local_brownian zeta_line_local_w48 size_local_800 zeta_line_local_polar; do
    nice -n 10 $PY -m spectralcells sweep runs/sweeps/$s.toml --workers 2 --no-plot "$@" \
        >> out/logs/$s.log 2>&1
done
