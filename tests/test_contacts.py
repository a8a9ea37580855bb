"""The neighbour record written while a run goes, against the contacts of stored phi."""
import numpy as np
import pytest
import xarray as xr

from conftest import make_scene
from spectralcells import analysis as an, contacts, kernels, physics
from spectralcells.runner import run_scene
from spectralcells.simulation import initial_state
from spectralcells.windows import Windows, window_grid

LAM = 1.5


@pytest.fixture(scope="module")
def relaxed():
    """A relaxed, confluent layer of 32 cells on the box, with adhesion."""
    s = make_scene("", **{"domain.size": [40, 40], "cells.count": 32, "cells.relax": 150,
                          "time.dt": 0.5, "seed": 5, "model.omega": 0.01})
    sim, st = initial_state(s)
    return sim, sim.phi_on_box(st)


@pytest.mark.skipif(not kernels.AVAILABLE, reason="the fused pair sums need numba")
def test_pairs_match_the_full_integrals_on_the_box_and_on_windows(relaxed):
    """Every pair above contact_min is found, with l_ij within 5e-3 of the full
    (12/lam) int phi_i^2 phi_j^2, on the box and on windows of the same fields."""
    sim, phi = relaxed
    n = phi.shape[0]
    full = an.contact_lengths(phi, sim.grid.dA, LAM)
    i, j, l, dropped = contacts.contact_pairs(phi, None, sim.grid.shape, sim.grid.dA, LAM, 0.05)
    assert np.all(i < j)
    recorded = set(zip(i.tolist(), j.tolist()))
    assert set(zip(*[a.tolist() for a in np.nonzero(np.triu(full >= 0.06, 1))])) <= recorded
    assert np.max(np.abs(full[i, j] - l)) < 5e-3
    # touching pairs exist and are well above the neighbour threshold
    assert np.sum(l > 0.3) >= 2 * n
    W = Windows(sim.grid, window_grid(sim.grid, 20))
    cx, cy = physics.centre_of_mass(sim.grid.rfft2(phi), sim.grid)
    o = W.origins_for(cx, cy)
    pw = W.cut(phi, o)
    iw, jw, lw, dw = contacts.contact_pairs(pw, o, sim.grid.shape, sim.grid.dA, LAM, 0.05)
    assert dw == 0
    fullw = an.contact_lengths(W.to_grid(pw, o), sim.grid.dA, LAM)
    assert np.max(np.abs(fullw[iw, jw] - lw)) < 5e-3
    strong = set(zip(i[l > 0.2].tolist(), j[l > 0.2].tolist()))
    assert strong == set(zip(iw[lw > 0.2].tolist(), jw[lw > 0.2].tolist()))


def test_numpy_fallback_is_the_full_integral(relaxed):
    sim, phi = relaxed
    full = an.contact_lengths(phi, sim.grid.dA, LAM)
    i, j, l, _ = contacts._contact_pairs_numpy(phi, np.zeros((phi.shape[0], 2), np.int64),
                                               sim.grid.shape, 12 * sim.grid.dA / LAM, 0.05)
    np.testing.assert_allclose(l, full[i, j], rtol=1e-12)
    assert set(zip(i.tolist(), j.tolist())) == \
        set(zip(*[a.tolist() for a in np.nonzero(np.triu(full >= 0.05, 1))]))


@pytest.mark.parametrize("window", [0, 24])
def test_rate_from_the_record_equals_the_rate_from_phi(tmp_path, window):
    """An active layer sampled every time unit: the neighbour graph from the record and
    from the stored phi frames give the same rearrangement rate (within the record's
    5e-3 truncation, which can flip a contact sitting at a threshold)."""
    s = make_scene("", **{"domain.size": [40, 40], "cells.count": 32, "cells.relax": 60,
                          "time.dt": 0.5, "time.duration": 120, "time.output_interval": 1,
                          "seed": 2, "model.zeta": 0.04, "model.alpha": 0.05,
                          "numerics.window": window})
    out = tmp_path / "r.nc"
    run_scene(s, out, force=True, progress=False, png=False, quiet=True)
    with xr.open_dataset(out) as ds:
        rec = an.neighbours(ds, source="record")
        phi = an.neighbours(ds, source="phi")
        assert rec.source == "record" and phi.source == "phi"
        assert np.array_equal(rec.time, phi.time)
        r_rec, r_phi = an.rearrangement_rate(ds, neighbours_=rec), \
            an.rearrangement_rate(ds, neighbours_=phi)
        assert r_phi > 1.0                        # the layer does rearrange
        assert abs(r_rec - r_phi) <= 0.03 * r_phi
        assert np.mean(rec.counts() != phi.counts()) < 0.01
        assert an.summary(ds)["neighbour_source"] == "record"
        # the record is a few pairs per cell and frame, not a field
        assert ds.sizes["contact"] < 6 * 32 * ds.sizes["time"]
        # a stride of 2 samples half the times: never more changes than at stride 1
        half = an.neighbours(ds, stride=2)
        assert half.time.size == (rec.time.size + 1) // 2
        with pytest.raises(ValueError, match="contact_min"):
            an.neighbours(ds, off=0.01, source="record")


def test_no_record_for_one_cell_or_when_switched_off(tmp_path):
    for overrides in ({"cells.count": 1}, {"output.contacts": False}):
        s = make_scene("", **{"domain.size": [24, 24], "cells.count": 4, "cells.relax": 2,
                              "time.dt": 0.5, "time.duration": 2, "time.output_interval": 1,
                              **overrides})
        out = tmp_path / "o.nc"
        run_scene(s, out, force=True, progress=False, png=False, quiet=True)
        with xr.open_dataset(out) as ds:
            assert "contact_start" not in ds and "contact" not in ds.dims
            if ds.sizes["cell"] > 1:
                assert an.neighbours(ds).source == "phi"
