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
sweep() {
    name=$1
    shift
    nice -n 10 $PY -m spectralcells sweep runs/sweeps/$name.toml --workers 2 --no-plot "$@" \
        >> out/logs/$name.log 2>&1
}
# the rigid zeta lines' points the window guard stopped on 32, again on 48 (their
# [[where]]), then the rest
sweep zeta_line_rules --retry-failed "$@"
sweep zeta_line --retry-failed "$@"
for s in zeta_line_local_w48 zeta_line_local_rules_w48 fig2c_local; do sweep $s "$@"; done
# Fig. 3c-f from the shape diagram's alpha = 0 column and zeta = 0 row (Voronoi fields
# from the per-cell series; the run files must still be on this machine)
runs=$(ls out/sweeps/fig2c_local/seed=*_zeta=0_alpha=*.nc \
          out/sweeps/fig2c_local/seed=*_zeta=*_alpha=0.nc 2>/dev/null \
       | grep -v -e '\.part\.' -e '\.failed\.' | sort -u)
[ -z "$runs" ] || nice -n 10 $PY runs/fig3.py --field voronoi --t-min 10000 $runs
for s in fig2d_local fig2c_local_brownian zeta_line_local_polar size_local_800 \
         zeta_line_box; do sweep $s "$@"; done
# the rigid zeta = 0.06 lines (Figs. 4d, 5b, 5d), now that the range check follows a
# squeezed cell's bulk value (runs/RESULTS.md, "The zeta = 0.06 lines")
for s in alpha_line_zeta0.06 alpha_line_zeta0.06_w64 omega_line; do sweep $s "$@"; done
# the local formulation at zeta = 0.06 (and 0.04) on the grid it needs there, h = 0.5 at
# dt = 0.25 (docs/numerics.md, "Sub-steps"): first on windows of 64 (a third of the
# whole box's points per cell), then on the whole box, the reference, at about 1.5 s
# of a free core a time unit after its seed's relaxation (about 40 minutes of a core
# shared three ways; zeta_line_local_strong_h05's seed 1 at zeta = 0.06 took 7493 s in
# all, RESULTS.md "The strong end of the local line"; once per seed: the two
# whole-box sweeps share it, out/sweeps/relaxed/, spectralcells/relaxed.py)
for s in alpha_line_local_zeta0.06_h05_w64 zeta_line_local_strong_h05_w64 \
         omega_line_local_h05_w64 alpha_line_local_zeta0.06_h05_dt0.25 \
         zeta_line_local_strong_h05; do
    sweep $s "$@"
done
# the D_pol run the ringing check stopped before its floor for jammed layers existed
sweep zeta_line_local_dpol --retry-failed "$@"
