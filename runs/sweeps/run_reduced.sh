#!/bin/sh
# The reduced sweeps behind runs/RESULTS.md, one after another on one worker process.
# 100 runs of 58 cells: zeta_line and fig2c at dt = 0.5 for 100 + 800 time units, the
# others at dt = 0.25 for 100 + 400 (dt = 0.5 trips the ringing guard at zeta >= 0.04 in
# velocity mode): about 35 minutes of one core at ~10 ms a step. Rerunning skips
# finished runs and only re-analyses them.
#   sh runs/sweeps/run_reduced.sh [extra spectralcells sweep options]
set -e
PY=${PY:-.venv/bin/python}
for s in fig2d_velocity alpha_line_zeta0.005 alpha_line_zeta0.06 omega_line zeta_line fig2c_shape; do
    $PY -m spectralcells sweep runs/sweeps/$s.toml --reduced --workers 1 "$@"
done
