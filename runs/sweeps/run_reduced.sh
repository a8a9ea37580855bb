#!/bin/sh
# The reduced sweeps behind runs/RESULTS.md, one after another on one worker process
# (91 runs of 1800 steps of 58 cells: about 30 minutes of one core at ~8 ms a step). Rerunning skips finished runs.
#   sh runs/sweeps/run_reduced.sh [extra spectralcells sweep options]
set -e
PY=${PY:-.venv/bin/python}
for s in zeta_line fig2c_shape fig2d_velocity alpha_line_zeta0.005 alpha_line_zeta0.06 omega_line; do
    $PY -m spectralcells sweep runs/sweeps/$s.toml --reduced --workers 1 "$@"
done
