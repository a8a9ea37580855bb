"""The benchmark measures the solver without changing what it computes."""
import csv

import numpy as np
import pytest

from spectralcells import bench
from spectralcells.grid import Grid
from spectralcells.initial import disc_fields
from spectralcells.simulation import Simulation

SMALL = dict(cells=6, size=32.0)


def _small_sim(scheme, **over):
    o = {"time.scheme": scheme, "model.zeta": 0.03, "numerics.planner": "estimate",
         "numerics.wisdom": False}
    o.update(over)
    return Simulation(bench.bench_scene(SMALL["cells"], SMALL["size"], overrides=o))


@pytest.mark.parametrize("scheme,advection", [("sbdf2", "translate"), ("sbdf1", "explicit"),
                                              ("cnab2", "translate")])
def test_timed_steps_leave_the_run_bit_identical(scheme, advection):
    """Timing the transforms alone between steps (with the solver's own plans) must
    not touch the state, the rates or the multistep history."""
    finals = []
    for timed in (True, False):
        sim = _small_sim(scheme, **{"numerics.advection": advection})
        centres = [(5.0, 6.0), (12.0, 9.0), (20.0, 25.0), (27.0, 12.0), (8.0, 20.0),
                   (16.0, 16.0)]
        phi = disc_fields(sim.grid, centres, 3.0, 1.5)
        st = sim.state_from_fields(phi, np.linspace(-3, 3, 6), np.random.default_rng(5))
        if timed:
            st, steps, pairs, phases = bench.timed_steps(sim, st, reps=4, warmup=2)
            assert len(steps) == len(pairs) == len(phases) == 4
        else:
            st = sim.run(st, 6)
        finals.append((st.phih.copy(), st.theta.copy()))
    assert np.array_equal(finals[0][0], finals[1][0])
    assert np.array_equal(finals[0][1], finals[1][1])


def test_resample_is_exact_for_band_limited_fields():
    coarse = Grid((24.0, 24.0), 1.0, planner="estimate", wisdom=False)
    fine = Grid((24.0, 24.0), 0.5, planner="estimate", wisdom=False)

    def field(g):
        X, Y = g.meshgrid()
        k = 2 * np.pi / 24.0
        return (np.sin(3 * k * X + 0.2) * np.cos(2 * k * Y) + 0.5 * np.cos(5 * k * Y - 1.0))[None]

    assert np.allclose(bench.resample(field(coarse), fine.shape), field(fine), atol=1e-12)
    assert np.allclose(bench.resample(field(fine), coarse.shape), field(coarse), atol=1e-12)
    # a relaxed-looking field survives the round trip through a finer grid
    disc = disc_fields(coarse, [(12.0, 12.0)], 5.0, 1.5)
    back = bench.resample(bench.resample(disc, fine.shape), coarse.shape)
    assert np.abs(back - disc).max() < 1e-3   # only the dropped Nyquist mode differs


def test_measure_case_row_and_csv(tmp_path):
    case = bench.paper_case(scene="tiny", relax=0.0, reps=3, **SMALL,
                            overrides={"numerics.planner": "estimate"})
    row = bench.measure_case(case)
    assert set(bench.COLUMNS) <= set(row)
    assert row["grid"] == "32x32" and row["cells"] == 6
    for key in ("ms_per_step", "fft_ratio", "ms_fft_pair", "peak_mb", "ms_step"):
        assert np.isfinite(row[key]) and row[key] > 0
    assert row["time_units_per_s"] == pytest.approx(case["dt"] / (row["ms_per_step"] * 1e-3))
    path = tmp_path / "bench.csv"
    bench.write_csv([row], path)
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    assert rows[0]["scene"] == "tiny" and list(rows[0]) == bench.COLUMNS
    assert "fft_ratio" in bench.format_table([row])


def test_windowed_case_times_the_windows(tmp_path, monkeypatch):
    """A bench case on per-cell windows relaxes on the windows (cached) and reports
    its cost per point of the windows."""
    monkeypatch.setenv("SPECTRALCELLS_CACHE", str(tmp_path))
    case = bench.paper_case(scene="tiny-window", cells=6, size=40.0, relax=2.0, reps=3,
                            window=20.0, dt=1.0, overrides={"numerics.planner": "estimate"})
    row = bench.measure_case(case)
    assert row["window"] == "20x20" and row["grid"] == "40x40"
    assert row["ns_per_cell_point"] == pytest.approx(1e6 * row["ms_per_step"] / (6 * 400))
    phi, origin, theta = bench.relaxed_windows(6, 40.0, 2.0, 20.0, quiet=True)
    assert phi.shape == (6, 20, 20) and origin.shape == (6, 2) and theta.shape == (6,)


def test_error_column_reads_the_study_that_measured_the_setting():
    """The bench's error column is the committed study's number for exactly that
    setting, and blank where no study measured it."""
    import csv
    import math

    from spectralcells import bench

    def err(**over):
        return bench.known_error(bench.bench_scene(233, 108.0, overrides=over))

    with open(bench.STUDIES / "throughput.csv", newline="") as fh:
        want = next(float(r["error"]) for r in csv.DictReader(fh)
                    if r["method"] == "spectral" and r["scheme"] == "sbdf1"
                    and float(r["dt"]) == 1.0 and r["coupling"] == "implicit"
                    and r["dtype"] == "float64")
    assert err(**{"time.dt": 1.0}) == (want, "throughput")
    e, measure = err(**{"model.velocity": "local", "time.dt": 2.0, "time.scheme": "sbdf2",
                        "numerics.window": 32, "numerics.stabiliser": 0.5})
    assert measure == "stabiliser" and 1e-3 < e < 0.0439   # below the FD reference's
    # in single precision: its own measurement (stabiliser_float32.csv), not float64's
    e32, m32 = err(**{"model.velocity": "local", "time.dt": 2.0, "time.scheme": "sbdf2",
                      "numerics.window": 32, "numerics.stabiliser": 0.5,
                      "numerics.dtype": "float32"})
    assert m32 == "stabiliser" and e32 != e and abs(e32 - e) < 1e-4 * e
    assert math.isnan(err(**{"model.velocity": "local", "time.dt": 1.0,
                             "time.scheme": "sbdf2", "numerics.window": 32,
                             "numerics.stabiliser": 0.5, "numerics.dtype": "float32"})[0])
    # a rung measured apart (dt = 2.5 over 20 time units), in both precisions; its
    # run of dt = 2 does not make that setting's number ambiguous
    for dtype in ("float64", "float32"):
        e25, m25 = err(**{"model.velocity": "local", "time.dt": bench.FASTEST_LOCAL_DT,
                          "time.scheme": "sbdf2", "numerics.window": 32,
                          "numerics.stabiliser": 0.5, "numerics.dtype": dtype})
        assert m25 == "stabiliser" and e < e25 < 0.0439
    assert math.isnan(err(**{"time.dt": 0.1})[0])            # never measured
    assert math.isnan(bench.known_error(bench.bench_scene(58, 54.0))[0])   # not the paper's
