"""The tables in docs/*.md are generated from the committed CSVs (docs/make_tables.py):
a CSV changed without `make docs` leaves a stale table, and this test fails."""
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = ROOT / "docs" / "make_tables.py"


def _make_results():
    """A fresh copy of runs/make_results.py (a script, not a module of the package): a
    test may replace its ``read`` without touching another test's."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_results",
                                                  ROOT / "runs" / "make_results.py")
    mr = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mr)
    return mr


def _copy(tmp_path):
    shutil.copytree(ROOT / "docs", tmp_path / "docs")
    shutil.copytree(ROOT / "validation" / "results", tmp_path / "validation" / "results")
    return tmp_path


def _generate(root, *args):
    return subprocess.run([sys.executable, str(SCRIPT), "--root", str(root), *args],
                          capture_output=True, text=True)


def test_committed_docs_equal_the_regenerated_tables(tmp_path):
    root = _copy(tmp_path)
    r = _generate(root)
    assert r.returncode == 0, r.stderr
    stale = [md.name for md in sorted((ROOT / "docs").glob("*.md"))
             if (root / "docs" / md.name).read_text() != md.read_text()]
    assert not stale, f"tables out of date in {stale}: run `make docs` and commit"


def test_every_marker_is_filled_and_check_sees_a_stale_table(tmp_path):
    root = _copy(tmp_path)
    perf = root / "docs" / "performance.md"
    text = perf.read_text()
    assert "<!-- table:bench -->\n<!-- /table -->" not in text, "an empty table"
    # edit one number of a CSV: --check must fail, a rerun must bring the number in
    csv = root / "validation" / "results" / "bench_run2.csv"
    lines = csv.read_text().splitlines()
    fields = lines[1].split(",")
    assert fields[0] == "paper" and fields[3] == "1" and fields[4] == "float64"
    fields[7] = "12345"                     # ms_per_step of the paper's step
    csv.write_text("\n".join([lines[0], ",".join(fields)] + lines[2:]) + "\n")
    assert _generate(root, "--check").returncode == 1
    assert perf.read_text() == text, "--check must not write"
    assert _generate(root).returncode == 0
    assert "| 12345 |" in perf.read_text()


def test_unknown_table_is_an_error(tmp_path):
    root = _copy(tmp_path)
    (root / "docs" / "extra.md").write_text("<!-- table:nonsense -->\n<!-- /table -->\n")
    r = _generate(root)
    assert r.returncode != 0 and "nonsense" in r.stderr


@pytest.mark.parametrize("name", ["model", "numerics", "validation", "performance",
                                  "reliability", "analysis"])
def test_docs_have_no_dated_lab_notebook_entries(name):
    text = (ROOT / "docs" / f"{name}.md").read_text().lower()
    for phrase in ("slow spell", "previous commit", "this session", " utc", "2026-"):
        assert phrase not in text, f"docs/{name}.md: {phrase!r}"


def test_readme_is_short_and_keeps_the_set_up_commands():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 250
    for needle in ("make run", "make test", "spectralcells run", "spectralcells analyze",
                   "spectralcells plot", "spectralcells sweep", "spectralcells bench"):
        assert needle in text, needle


LINK = re.compile(r"\]\(([^)#\s]*)(?:#([^)]*))?\)")


def _anchors(path):
    """GitHub's heading anchors: lower case, punctuation dropped, spaces to hyphens."""
    heads = re.findall(r"^#+ (.*)$", path.read_text(), re.MULTILINE)
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in heads}


@pytest.mark.parametrize("md", ["README.md"] + [f"docs/{n}.md" for n in
                                                ("model", "numerics", "validation",
                                                 "performance", "reliability", "analysis")])
def test_relative_links_point_to_files(md):
    path = ROOT / md
    for target, anchor in LINK.findall(path.read_text()):
        if "://" in target:
            continue
        dest = path.parent / target if target else path
        assert dest.exists(), f"{md}: broken link {target}"
        if anchor and dest.suffix == ".md":
            assert anchor in _anchors(dest), f"{md}: no heading #{anchor} in {target or md}"


def test_results_tables_equal_the_committed_csvs():
    """runs/RESULTS.md's tables come from runs/results/*.csv (runs/make_results.py):
    a CSV changed without regenerating leaves a stale table, and this fails."""
    r = subprocess.run([sys.executable, str(ROOT / "runs" / "make_results.py"), "--check"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def _numerics_table():
    """``{key: (default, purpose)}`` of docs/numerics.md's table of `numerics` options."""
    text = (ROOT / "docs" / "numerics.md").read_text()
    section = text.split("## `numerics` options", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in section.splitlines():
        m = re.match(r"\|\s*`(\w+)`\s*\|([^|]*)\|(.*)\|\s*$", line)
        if m:
            rows[m.group(1)] = (m.group(2).strip(), m.group(3).strip())
    return rows


def _shown(value):
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def test_every_numerics_option_has_one_line_with_its_default_and_purpose():
    """A key added to scene.Numerics without a line in docs/numerics.md (or a line left
    for a key that went) fails here; so does a default that drifted."""
    from dataclasses import fields

    from spectralcells.scene import Numerics

    rows = _numerics_table()
    keys = [f.name for f in fields(Numerics)]
    assert sorted(rows) == sorted(keys), "docs/numerics.md's options table and " \
        f"scene.Numerics differ: missing {sorted(set(keys) - set(rows))}, " \
        f"stale {sorted(set(rows) - set(keys))}"
    for f in fields(Numerics):
        default, purpose = rows[f.name]
        assert default == _shown(f.default), (f.name, default, f.default)
        assert len(purpose) >= 10, f"numerics.{f.name}: no purpose given"


def test_a_diagram_point_is_read_at_either_rate_threshold():
    """runs/make_results.py's diagram states: jammed or liquid by the rate at the
    threshold asked for; a flocking diagram keeps its flocking runs, liquid-like or
    solid-like by that rate, and, at the paper's threshold, the sweep's own label for
    the others; a stopped run stays stopped, and no rate reads
    as no state."""
    mr = _make_results()
    rate = {"rearrangement_rate": "0.5", "state": "liquid"}
    assert mr.diagram_state(rate, False) == "liquid"
    assert mr.diagram_state(rate, False, 1.5) == "jammed"
    # a flock is one of section 3.4's two kinds, by the rate at the threshold asked for
    assert mr.diagram_state({**rate, "state": "flocking"}, True) == "flocking, liquid-like"
    assert mr.diagram_state({**rate, "state": "flocking"}, True, 1.5) == "flocking, solid-like"
    assert mr.diagram_state({**rate, "state": "liquid"}, True) == "liquid"
    assert mr.diagram_state({**rate, "state": "liquid"}, True, 1.5) == "jammed"
    assert mr.diagram_state({**rate, "state": "diverged"}, False, 1.5) == "diverged"
    # a run without a rate (a stopped one whose label is not "diverged") is neither
    # state; NaN < threshold is false, and had read as liquid
    assert mr.diagram_state({"rearrangement_rate": "nan", "state": ""}, False) == ""
    assert mr.agreeing_thresholds(float("nan"), "liquid") == []
    assert mr.agreeing_thresholds(0.5, "liquid") == ["0.15"]
    rows = [{"model.alpha": "0", "model.zeta": "0.02", **rate},
            {"model.alpha": "0", "model.zeta": "0.02", "rearrangement_rate": "2.0",
             "state": "liquid"}]
    assert mr.diagram_states(rows, False) == {(0.0, 0.02): "liquid"}
    assert mr.diagram_states(rows, False, 1.5) == {(0.0, 0.02): "jammed 1, liquid 1"}


def test_the_diagram_claims_read_the_rows_of_fig_2d():
    """runs/make_results.py's readings of Fig. 2d's diagram: the flock kinds agree with
    the paper when some row has a liquid-like flock at a smaller alpha than a solid-like
    one and no row the other way round; the flock is "destroyed" by zeta when the
    weakest alpha that flocks never falls as zeta grows and ends larger. Fig. 2c's
    Brownian diagram is "very similar" to the shape one when nine in ten of the points
    with a polar force that both have share their state."""
    mr = _make_results()

    def run(a, z, state, rate):
        return {"model.alpha": str(a), "model.zeta": str(z), "state": state,
                "rearrangement_rate": str(rate)}

    def reading(rows):
        mr.read = lambda name: rows
        return mr.c_diagram_flock_kinds()[1], mr.c_diagram_flock_destroyed()[1]

    # zeta = 0: solid-like flocks; 0.02: liquid-like at 0.02, solid-like at 0.08; 0.03:
    # no flock at 0.02, liquid-like at 0.08; the alpha = 0 column is left out
    paper_like = [run(0, 0, "flocking", 0.0), run(0.02, 0, "flocking", 0.01),
                  run(0.08, 0, "flocking", 0.01), run(0.02, 0.02, "flocking", 0.5),
                  run(0.08, 0.02, "flocking", 0.05), run(0.02, 0.03, "liquid", 2.0),
                  run(0.08, 0.03, "flocking", 3.0)]
    kinds, destroyed = reading(paper_like)
    assert "zeta 0: S S; zeta 0.02: L S; zeta 0.03: - L" in kinds
    assert kinds.endswith("at zeta = 0.02 **agrees**")
    assert destroyed.endswith("0.02 at zeta = 0, 0.02 at zeta = 0.02, 0.08 at zeta = 0.03 "
                              "**agrees**")
    # solid-like before liquid-like in a row, and a flock that zeta does not break
    other = [run(0.02, 0, "flocking", 0.5), run(0.08, 0, "flocking", 0.01),
             run(0.02, 0.02, "flocking", 0.01), run(0.08, 0.02, "flocking", 0.5)]
    kinds, destroyed = reading(other)
    assert kinds.endswith("**disagrees**") and destroyed.endswith("**disagrees**")
    assert reading([]) == ("", "")

    # the Brownian diagram against the shape one: the points with a polar force that
    # both have, by the rate; the shared alpha = 0 column does not count
    shape = [run(0, 0, "jammed", 0.01), run(0.02, 0, "liquid", 0.5),
             run(0.04, 0, "liquid", 1.0)]
    tables = {"fig2c_local": shape, "fig2c_local_brownian": shape[:2]}
    mr.read = lambda name: tables[name]
    assert mr.c_brownian_like_shape()[1] == ("1 of 1 points with a polar force in the same "
                                             "state; 1 of the 2 run so far **agrees**")
    tables["fig2c_local_brownian"] = [shape[0], run(0.02, 0, "jammed", 0.1)]
    assert mr.c_brownian_like_shape()[1].endswith("shape liquid, Brownian jammed); 1 of the "
                                                  "2 run so far **disagrees**")
    # a point a guard stopped is no state: left out, not counted as differing
    tables["fig2c_local_brownian"] = [shape[0], run(0.02, 0, "diverged", "nan")]
    assert mr.c_brownian_like_shape() == ("", "")
    tables["fig2c_local_brownian"] = shape[:1]
    assert mr.c_brownian_like_shape() == ("", "")


def test_the_strong_zeta_claims_read_their_lines():
    """runs/make_results.py's readings of Figs. 4d, 5b, 5d: a rate rising at every step
    of alpha and liquid throughout is the paper's "smoother increase" (a jammed point or a
    fall is not); D rising at every step of omega is "steadily increases"; D at the
    largest alpha below D at alpha = 0 is "reducing D". Seeds are averaged first, a
    change counts only beyond twice the two points' combined standard error, and a
    point with one seed leaves the reading unresolved."""
    mr = _make_results()

    def rows(x, pairs, col, spread=0.01):
        """Two seeds a point, ``v -+ spread`` (standard error ``spread``)."""
        return [{x: str(a), col: str(v + e), "state": "liquid"} for a, v in pairs
                for e in (-spread, spread)]

    rate = "rearrangement_rate"
    assert mr.rate_alpha_smooth(rows("model.alpha", [(0, 1.0), (0.05, 2.0), (0.1, 3.0)],
                                     rate)).endswith("**agrees**")
    # rising, but jammed at alpha = 0: a crossover along the line
    assert mr.rate_alpha_smooth(rows("model.alpha", [(0, 0.1), (0.05, 2.0)],
                                     rate)).endswith("**disagrees**")
    # a fall
    assert mr.rate_alpha_smooth(rows("model.alpha", [(0, 2.0), (0.05, 1.5)],
                                     rate)).endswith("**disagrees**")
    # a rise of 0.02 with standard errors of 0.01 at each end: within the seeds' spread
    flat = mr.rate_alpha_smooth(rows("model.alpha", [(0, 20.8), (0.1, 20.82)], rate))
    assert flat.endswith("**disagrees**") and "within the seeds' spread" in flat
    # one seed at a point: the means, and no reading either way
    one = mr.rate_alpha_smooth(rows("model.alpha", [(0, 1.0)], rate)
                               + [{"model.alpha": "0.1", rate: "3.0", "state": "liquid"}])
    assert one.endswith("**not resolved**")
    d = "deformation"
    assert mr.d_omega_rises(rows("model.omega", [(0, 1.0), (0.01, 1.1)], d)).endswith(
        "**agrees**")
    assert mr.d_omega_rises(rows("model.omega", [(0, 1.0), (0.005, 1.2), (0.01, 1.1)],
                                 d)).endswith("**disagrees**")
    assert mr.d_alpha_falls(rows("model.alpha", [(0, 1.4), (0.05, 1.45), (0.1, 1.3)],
                                 d)).endswith("**agrees**")
    assert mr.d_alpha_falls(rows("model.alpha", [(0, 1.4), (0.1, 1.5)], d)).endswith(
        "**disagrees**")
    assert mr.d_alpha_falls(rows("model.alpha", [(0, 1.37), (0.1, 1.36)], d)).endswith(
        "**disagrees**")
    # one point: its value, no reading
    assert "agrees" not in mr.d_alpha_falls(rows("model.alpha", [(0, 1.4)], d))


def test_the_local_strong_claim_names_the_guard_that_stops_it(monkeypatch):
    """The local formulation's zeta = 0.06 column of the claims: the geometry, step,
    guard and stop of each try, from runs/guard_check.py's rows (other points and sweeps
    ignored); without rows, plainly not run."""
    mr = _make_results()
    msg = "the area of cell 140 is -84 % off pi R^2 = 50.27 (allowed ...) at t = 230"
    rows = [{"sweep": "zeta_line_local_strong", "point": "seed=1 model.zeta=0.06",
             "set": "time.dt=0.5", "check": "area", "time": "230", "message": msg},
            {"sweep": "zeta_line_local_strong", "point": "seed=1 model.zeta=0.06",
             "set": "time.dt=0.5 numerics.window=0 numerics.dtype=float32",
             "check": "spike", "time": "252", "message": "the velocity of cell 224 ..."},
            {"sweep": "zeta_line_local_strong", "point": "seed=1 model.zeta=0.04",
             "set": "", "check": "window", "time": "99", "message": ""},
            {"sweep": "other", "point": "model.zeta=0.06", "set": "", "check": "range",
             "time": "1", "message": ""}]
    monkeypatch.setattr(mr, "read", lambda name: rows if name == "guard_check" else [])
    assert mr.local_strong() == (
        "not run at full size: windows of 48, dt = 0.5: area check, a cell at 16 % of pi R^2, "
        "t = 230; the whole box in float32, dt = 0.5: spike check, t = 252 "
        "(runs/guard_check.py)")
    # the sub-stepped tries on the whole box: how many of them stopped
    tries = [{"state": "diverged"}, {"state": "diverged"}, {"state": "liquid"}]
    monkeypatch.setattr(mr, "read", lambda name: {"guard_check": rows,
                                                  "alpha_line_local_zeta0.06_box": tries}
                        .get(name, []))
    assert mr.local_strong().endswith(
        "(runs/guard_check.py); the whole box with sub-steps, dt = 0.5: 2 of 3 runs stopped "
        "by squeezed cells that a grid of half the spacing resolves (section \"The "
        "`zeta = 0.06` lines\")")
    monkeypatch.setattr(mr, "read", lambda name: [])
    assert mr.local_strong() == "not run at full size"


def test_the_sweeps_table_counts_each_files_runs_from_its_committed_rows(tmp_path,
                                                                         monkeypatch):
    """RESULTS.md's table of where each sweep stands: a file's grid against the rows of
    its committed table, a row stopped by a guard apart from the finished ones, and the
    estimate of what is left from the median of the runs that ran (a copied row, which
    cost nothing, left out of the median)."""
    mr = _make_results()
    sweeps, results = tmp_path / "sweeps", tmp_path / "results"
    sweeps.mkdir()
    results.mkdir()
    grid = '[grid]\nseed = [1, 2]\n"model.zeta" = [0, 0.01]\n'
    (sweeps / "line.toml").write_text(f'name = "line"\ncsv = "../results/line.csv"\n{grid}')
    (sweeps / "elsewhere.toml").write_text(f'name = "elsewhere"\n{grid}')
    cols = "seed,model.zeta,state,status,wall\n"
    (results / "line.csv").write_text(cols + "1,0,liquid,ran,3600\n2,0,diverged,failed,60\n"
                                      "1,0.01,liquid,resumed,7200\n2,0.01,liquid,copied,0\n")
    monkeypatch.setattr(mr, "SWEEPS", sweeps)
    monkeypatch.setattr(mr, "RESULTS", results)
    lines = mr.t_sweeps(None).splitlines()
    assert "| `elsewhere.toml` | not committed | 4 |  |  | 4 |  |  |" in lines
    # two finished and the copy; the median of 1 and 2 hours; nothing left to estimate
    assert "| `line.toml` | `line.csv` | 4 | 3 | 1 | 0 | 1.50 |  |" in lines
    (results / "line.csv").write_text(cols + "1,0,liquid,ran,3600\n1,0.01,liquid,ran,7200\n")
    assert "| `line.toml` | `line.csv` | 4 | 2 | 0 | 2 | 1.50 | 3.0 |" in mr.t_sweeps(None)


def test_the_brownian_table_divides_point_by_point_where_both_finished():
    """The Brownian diagram against the shape one: ratios of seed means at the points
    both have finished with a polar force; the shared alpha = 0 column and a point a
    guard stopped are left out, and the last row is the median of each ratio."""
    mr = _make_results()

    def run(z, a, rate, d, v, state="liquid"):
        return {"model.zeta": str(z), "model.alpha": str(a), "state": state,
                "rearrangement_rate": str(rate), "deformation": str(d), "speed": str(v),
                "vicsek": "0.1"}

    shape = [run(0, 0, 0.01, 1, 1), run(0, 0.02, 1.0, 1.0, 0.01),
             run(0, 0.04, 2.0, 1.0, 0.02), run(0.01, 0.04, 4.0, 2.0, 0.04)]
    brownian = [run(0, 0, 0.01, 1, 1), run(0, 0.02, 0.5, 1.0, 0.01),
                run(0, 0.02, 1.5, 1.4, 0.03),   # a second seed: the means are taken
                run(0, 0.04, 3.0, 1.5, 0.01), run(0.01, 0.04, 0, 0, 0, state="diverged")]
    tables = {"fig2c_local": shape, "fig2c_local_brownian": brownian}
    mr.read = lambda name: tables[name]
    lines = mr.t_brownian_shape(None).splitlines()
    assert lines[2:] == ["| 0 | 0.02 | 1.00 | 1.00 | 1.00 | 1.20 | 2.00 |",
                         "| 0 | 0.04 | 2.00 | 3.00 | 1.50 | 1.50 | 0.50 |",
                         "| median |  |  |  | 1.25 | 1.35 | 1.25 |"]
    tables["fig2c_local_brownian"] = brownian[:1]
    assert mr.t_brownian_shape(None) == "(not run yet)\n"


def test_the_rules_seeds_table_pairs_each_seed_and_averages_the_ratios():
    """Seeds 2 and 3 of both rules beside seed 1 of the diagrams: ratios within a seed,
    then per alpha the seed means of the rates and the mean ± standard error of each
    ratio; a seed a guard stopped for one rule leaves that seed out of the pairs, and
    points off zeta = 0 or off the file's alphas are not read."""
    mr = _make_results()

    def run(seed, a, rate, d=1.0, v=0.01, mode=None, z=0, state="liquid"):
        r = {"seed": str(seed), "model.zeta": str(z), "model.alpha": str(a), "state": state,
             "rearrangement_rate": str(rate), "deformation": str(d), "speed": str(v),
             "vicsek": "0.1"}
        if mode:
            r["model.polarity.mode"] = mode
        return r

    tables = {
        "fig2c_local": [run(1, 0.02, 1.0), run(1, 0.04, 9.0), run(1, 0.02, 7.0, z=0.01)],
        "fig2c_local_brownian": [run(1, 0.02, 0.8, d=1.1), run(1, 0.02, 7.0, z=0.01)],
        "fig2c_local_rules_seeds": [
            run(2, 0.02, 2.0, mode="shape"), run(2, 0.02, 1.8, v=0.02, mode="brownian"),
            run(3, 0.02, 1.0, mode="shape"), run(3, 0.02, 0.7, mode="brownian"),
            run(2, 0.04, 1.0, mode="shape"),
            run(2, 0.04, 0.0, mode="brownian", state="diverged")]}
    mr.read = lambda name: tables.get(name, [])
    lines = mr.t_rules_seeds(None).splitlines()
    # rate ratios 0.8, 0.9, 0.7: mean 0.8, standard error 0.1 / sqrt(3), 3.5 of them below 1
    assert lines[2:] == [
        "| 0.02 | 1 | 1.00 | 0.800 | 0.80 | 1.10 | 1.00 |  |",
        "| 0.02 | 2 | 2.00 | 1.80 | 0.90 | 1.00 | 2.00 |  |",
        "| 0.02 | 3 | 1.00 | 0.700 | 0.70 | 1.00 | 1.00 |  |",
        "| 0.02 | mean of 3 | 1.33 ± 0.33 | 1.10 ± 0.35 | 0.80 ± 0.06 | 1.03 ± 0.03 "
        "| 1.33 ± 0.33 | -3.5 |"]
    tables["fig2c_local_rules_seeds"] = []
    assert mr.t_rules_seeds(None) == "(not run yet)\n"


def test_the_windows_column_names_a_grid_finer_than_the_papers():
    """A point's windows, with the grid spacing where it is not the paper's h = 1 (the
    local zeta line's strongest points run at h = 0.5): seeds on one grid read once, a
    mix of grids each, and a stopped seed not at all."""
    mr = _make_results()
    w32 = {"numerics.window": "32", "state": "liquid"}
    w64 = {"numerics.window": "64", "domain.spacing": "0.5", "state": "liquid"}
    assert mr.windows_of([w32, w32]) == "32"
    assert mr.windows_of([w64, w64]) == "64 at h = 0.5"
    assert mr.windows_of([w64, w32]) == "32, 64 at h = 0.5"
    assert mr.windows_of([w32, {**w64, "state": "diverged"}]) == "32"
    # seeds of one point at two steps: each says its own
    assert (mr.windows_of([{**w64, "time.dt": "0.25"}, {**w64, "time.dt": "0.125"}])
            == "64 at h = 0.5 (dt = 0.125), 64 at h = 0.5 (dt = 0.25)")
    assert mr.windows_of([{**w64, "time.dt": "0.25"}] * 2) == "64 at h = 0.5"


def test_the_box_check_sets_each_geometry_against_the_box_over_one_stretch():
    """runs/stretch_rows.py's rows side by side: over each stretch of time the box's mean
    is the reference, and every windowed geometry reads its difference from it."""
    mr = _make_results()

    def row(window, rate, t1=2000):
        return {"numerics.window": window, "time.dt": "0.25", "t_min": "1000",
                "t_max": str(t1), "rearrangement_rate": str(rate), "deformation": "4",
                "speed": "0.05", "vicsek": "0.1"}

    text = mr.stretch_table([row("0", 8.0), row("0", 10.0), row("64", 8.1),
                             row("64", 7.0, t1=1500)])
    lines = [ln for ln in text.splitlines() if ln.startswith("| 1000-")]
    assert len(lines) == 3
    box, win = (ln for ln in lines if ln.startswith("| 1000-2000"))
    assert "whole box, dt = 0.25 | 2 | 9.000 ± 1.0 |  | 4.000" in box
    # 8.1 against the box's mean of 9: -10 %; D the same
    assert "windows of 64, dt = 0.25 | 1 | 8.100 | -10.0 % | 4.000 | +0.0 %" in win
    # a stretch the box has not reached has no reference
    (alone,) = (ln for ln in lines if ln.startswith("| 1000-1500"))
    assert "%" not in alone
    assert mr.stretch_table([]) == "(not run yet)\n"


def test_the_fig3_line_table_gives_each_points_stretch_and_grid():
    """The lines' Fig. 3 lengths mix protocols (the local zeta line's strong end is
    sampled over t = 1000-3000 on h = 0.5, the rest over 10000-30000 on h = 1): each row
    names its own stretch and grid spacing, read from its runs and its sweep's [set]."""
    mr = _make_results()

    def rows(run, t0, t1, zero_at):
        # C falls linearly from 1 at r = 0 to 0 at r = zero_at diameters
        return [{"run": run, "t_min": str(t0), "t_max": str(t1), "r_diameters": str(r),
                 "C_vv_less_mean": str(1 - r / zero_at), "C_ww": str(1 - r / zero_at)}
                for r in (0.0, 0.5, 1.0, 1.5, 2.0, 2.5)]

    strong = "zeta_line_local_strong_h05_w64"
    mr.fig3_line_runs = lambda: {
        ("local", "model.zeta", 0.02): [rows("zeta_line_local/seed=1_zeta=0.02",
                                             10000, 30000, 2.0)],
        ("local", "model.zeta", 0.06): [rows(f"{strong}/seed=1_zeta=0.06", 1000, 3000, 1.0),
                                        rows(f"{strong}/seed=2_zeta=0.06", 1000, 3000, 2.0)]}
    mr.sweep_row = lambda run: {"rearrangement_rate": "8"}
    lines = [ln for ln in mr.t_fig3_zeta_lines(None).splitlines() if ln.startswith("| local")]
    assert len(lines) == 2
    assert "| 0.02 | 1 | 10000-30000 | 1 | 8.00 | liquid | 2.00 | 1.80 | 2.00 |" in lines[0]
    # two seeds: zeros at 1 and 2 diameters, mean 1.5 ± 0.5
    assert "| 0.06 | 2 | 1000-3000 | 0.5 | 8.00 | liquid | 1.50 ± 0.50 |" in lines[1]


def test_a_key_a_sweep_sets_for_every_run_fills_its_rows():
    """A key in a sweep's [set] is no column of its CSV: the tables take it from the
    file (runs/sweeps/omega_line_local_h05_w64.toml sets the shape rule and h = 0.5),
    and a row's own value wins."""
    mr = _make_results()
    rows = {"omega_line_local_h05_w64": [{"model.omega": "0.01"},
                                         {"model.omega": "0", "domain.spacing": "1"}]}
    mr.read = lambda name: rows.get(name, [])
    a, b = mr.rows_with_set(["omega_line_local_h05_w64"],
                            ("model.polarity.mode", "domain.spacing", "numerics.threads"))
    assert a == {"model.omega": "0.01", "model.polarity.mode": "shape",
                 "domain.spacing": "0.5"}
    assert b["domain.spacing"] == "1" and "numerics.threads" not in b


def test_the_grid_table_sets_each_spacing_against_the_other():
    """zeta_grid_local.toml runs zeta = 0.03 on h = 1 and h = 0.5 with the rest held
    fixed; its table pairs the two spacings at the zeta its [set] gives, each side's
    seed mean ± se and their difference over the combined error."""
    mr = _make_results()
    rows = [{"seed": str(s), "domain.spacing": h, "state": "liquid",
             "rearrangement_rate": str(v), "deformation": str(v), "speed": str(v),
             "vicsek": str(v)}
            for s, h, v in ((1, "1", 3.0), (2, "1", 3.2), (1, "0.5", 4.0), (2, "0.5", 4.2))]
    mr.read = lambda name: rows if name == "zeta_grid_local" else []
    (line,) = [ln for ln in mr.t_grid_local(None).splitlines() if ln.startswith("| 0.03")]
    # means 3.1 ± 0.1 and 4.1 ± 0.1: 1.0 / sqrt(0.02) = 7.1 combined errors apart
    assert line.startswith("| 0.03 | 2 / 2 | 3.10 ± 0.10 | 4.10 ± 0.10 | 7.1 |")
    mr.read = lambda name: []
    assert mr.t_grid_local(None) == "(not run yet)\n"


def test_fig5d_reads_the_other_rules_from_the_shape_rules_alpha_0():
    """Fig. 5d's other polarity rules run alpha = 0.1 only: their first point is the
    shape rule's alpha = 0 (no polar force, so the polarity does not act), and each is
    read as the shape rule is (D at the largest alpha below D at alpha = 0 by twice the
    combined error)."""
    mr = _make_results()

    def row(mode, alpha, d, seed):
        return {"model.velocity": "local", "model.polarity.mode": mode,
                "model.alpha": str(alpha), "deformation": str(d), "seed": str(seed),
                "state": "liquid"}

    rows = ([row("shape", 0, d, s) for s, d in ((1, 3.80), (2, 3.82))]
            + [row("shape", 0.1, d, s) for s, d in ((1, 3.83), (2, 3.81))]
            + [row("velocity", 0.1, d, s) for s, d in ((1, 3.40), (2, 3.42))]
            + [row("brownian", 0.1, 3.90, 1), row("shape", 0, 9.0, 3) | {"state": "diverged"}])
    mr.read_all = lambda names: rows
    rigid, local = mr.with_other_rules(("any",), mr.d_alpha_falls)()
    assert rigid == "not run at full size"
    assert local.startswith("shape rule: D 3.81 at alpha = 0, D 3.82 at alpha = 0.1; "
                            "seeds 2/2 **disagrees**")
    assert ("velocity rule (alpha = 0: the shape rule's runs): D 3.81 at alpha = 0, "
            "D 3.41 at alpha = 0.1; seeds 2/2 **agrees**") in local
    # one seed at 0.1: no error to read a change from the seeds' spread
    assert local.endswith("seeds 2/1 (one seed at a point) **not resolved**")
    # the figure's rows: each rule with runs gets the shape rule's finished alpha = 0
    # runs as its own; the stopped run stays out
    shared = mr.with_shared_start(rows)
    starts = [(r["model.polarity.mode"], r["seed"]) for r in shared
              if r["model.alpha"] == "0"]
    assert sorted(starts) == [("brownian", "1"), ("brownian", "2"), ("shape", "1"),
                              ("shape", "2"), ("velocity", "1"), ("velocity", "2")]
    assert len(shared) == len(rows) - 1 + 4


def test_the_step_table_reads_each_step_against_the_smallest():
    """The step's effect at the local zeta = 0.06 point: the run at its own small step
    and its state restarted at a larger one, over the same stretches (the whole, then
    its halves), each row against the smallest step's in percent."""
    mr = _make_results()

    def row(dt, t0, t1, d):
        return {"run": "x.nc", "time.dt": dt, "seed": "3", "t_min": str(t0),
                "t_max": str(t1), "rearrangement_rate": "8", "deformation": str(d),
                "speed": "0.05", "vicsek": "0.06", "state": "liquid"}

    rows = [row("0.0625", 1250, 2500, 3.80), row("0.25", 1250, 2500, 3.838),
            row("0.25", 1250, 1875, 3.7), row("0.0625", 1250, 1875, 3.7)]
    mr.read = lambda name: rows if name == "step_local_zeta0.06" else []
    lines = [ln for ln in mr.t_step_local_strong(None).splitlines() if ln.startswith("| 1250")]
    assert [ln.split(" | ")[:2] for ln in lines] == [
        ["| 1250-2500", "0.25"], ["| 1250-2500", "0.0625"],
        ["| 1250-1875", "0.25"], ["| 1250-1875", "0.0625"]]
    assert "| 3.838 | +1.0 % |" in lines[0] and "| 3.800 |  |" in lines[1]
    assert "| 3.700 | +0.0 % |" in lines[2]
