#!/bin/sh
# The reduced sweeps behind runs/RESULTS.md, one after another on one worker process.
# 100 runs of 58 cells: zeta_line and fig2c at dt = 0.5 for 100 + 800 time units, the
# others at dt = 0.25 for 100 + 400 (chosen when the explicit velocity coupling was the
# default: dt = 0.5 tripped its ringing guard at zeta >= 0.04 in velocity mode),
# omega_line at 0.125 (phi nears the range guard at omega = 0.02): about 35 minutes of
# one core. runs/RESULTS.md's tables were made with the explicit coupling (and omega_line
# at 0.25): add "numerics.coupling" = "explicit" to a file's [reduced.set] to reproduce
# them. Rerunning skips finished runs and only re-analyses them.
#   sh runs/sweeps/run_reduced.sh [extra spectralcells sweep options]
set -e
PY=${PY:-.venv/bin/python}
for s in fig2d_velocity alpha_line_zeta0.005 alpha_line_zeta0.06 omega_line zeta_line fig2c_shape; do
    $PY -m spectralcells sweep runs/sweeps/$s.toml --reduced --workers 1 "$@"
done
