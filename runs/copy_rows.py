"""Rows of one sweep's results table taken into another's, for points whose runs would be
the same: a sweep restarted then records them instead of running them.

    .venv/bin/python runs/copy_rows.py SRC DST --match KEY=VALUE ... --why TEXT

``SRC``, ``DST``: sweep files (``runs/sweeps/NAME.toml``). Every row of SRC's table
that has the ``--match`` values, and whose point is in DST's grid and not yet in DST's
table, is appended to DST's table with ``status`` = ``copied from SRC: WHY`` and
``wall`` 0 (DST spent no compute on it). The columns are DST's (its grid keys and
``[[where]]`` keys, then the observables); a column DST has and SRC's row lacks stops
the copy. Example: the stability diagrams' ``alpha = 0`` column, one set of runs for
all three polarity rules (without a polar force the rule does not enter the fields,
``tests/test_dynamics.py``)::

    .venv/bin/python runs/copy_rows.py runs/sweeps/fig2c_local.toml \\
        runs/sweeps/fig2d_local.toml --match model.alpha=0 \\
        --why "alpha = 0, where the polarity rule does not enter the fields"
"""
from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path


def main(argv=None) -> int:
    from spectralcells import scene as sc
    from spectralcells import sweep as sw

    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("src")
    p.add_argument("dst")
    p.add_argument("--match", nargs="+", required=True, metavar="KEY=VALUE")
    p.add_argument("--why", required=True)
    a = p.parse_args(argv)
    src, dst = sw.load(Path(a.src)), sw.load(Path(a.dst))
    match = dict(sc.parse_override(kv) for kv in a.match)
    rows = sw.table_rows(dst)
    have = sw.committed_rows(dst, rows)
    # SRC's rows with the --match values, read once
    source = [r for r in sw.table_rows(src)
              if all(sw.same_value(r.get(k, ""), v) for k, v in match.items())]
    if rows:
        columns = list(rows[0])
    else:   # the columns write_csv gives DST's first row
        columns = list(source[0]) if source else []
        missing = set(dst.grid) - set(columns)
        if missing:
            raise SystemExit(f"{a.src}'s table has no column {sorted(missing)}")
    new = []
    for i, point in enumerate(dst.points()):
        if i in have:
            continue
        r = next((r for r in source if sw.row_is(r, point)), None)
        if r is None or r.get("status") == "failed":
            continue
        lacking = [c for c in columns if c not in r and c not in ("status", "wall")]
        if lacking:
            raise SystemExit(f"{a.src}'s row for {point} lacks {lacking}")
        new.append({**{c: r.get(c, "") for c in columns},
                    "status": f"copied from {src.name}: {a.why}", "wall": "0"})
    if not new:
        print("nothing to copy")
        return 0
    path = Path(dst.csv)
    write_header = not path.exists()
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=columns, lineterminator="\n")
        if write_header:
            w.writeheader()
        w.writerows(new)
    for r in new:
        print("copied", {k: r[k] for k in dst.grid})
    return 0


if __name__ == "__main__":
    sys.exit(main())
