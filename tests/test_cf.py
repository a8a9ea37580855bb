"""CF-1.8 on the run output: the CF checker itself (cfchecker, with the tables it needs
shipped in tests/data/cf, since the output uses no standard names and the checker
would fetch the tables from the network), and the rules the writer implements one by
one: CF names (section 2.3: letters, digits, underscores), units that UDUNITS-2 parses
(only "1" and "rad" are used; cf-units parses them), a long_name on every variable, a
history, no calendar-time axis on a dimensionless time. Files written before (dotted
parameter names) stay readable."""
import re

import netCDF4
import numpy as np
import pytest

from spectralcells import analysis
from spectralcells import scene as S
from spectralcells.cli import main
from spectralcells.ncattrs import param_attr, read_param
from spectralcells.runner import run_scene

SCENE = """
name = "cf"
[domain]
size = [24, 24]
[time]
dt = 0.5
duration = 2
output_interval = 1
[cells]
count = 3
relax = 0
[model]
alpha = 0.07
[numerics]
planner = "estimate"
wisdom = false
"""
CF_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")
UDUNITS_USED = {"1", "rad"}    # both UDUNITS-2 units: dimensionless and the radian


@pytest.fixture(scope="module")
def output(tmp_path_factory):
    d = tmp_path_factory.mktemp("cf")
    f = d / "cf.toml"
    f.write_text(SCENE)
    out = d / "cf.nc"
    assert main(["run", str(f), "--out", str(out), "--no-progress", "--no-png",
                 "--set", "seed=4"]) == 0
    return out


def test_names_units_long_names_and_history(output):
    with netCDF4.Dataset(output) as ds:
        assert ds.Conventions == "CF-1.8"
        assert re.match(r"^\d{4}-\d\d-\d\dT\d\d:\d\d:\d\dZ spectralcells \S+: spectralcells run ",
                        ds.history), ds.history
        assert "--set seed=4" in ds.history
        for name in ds.ncattrs():
            assert CF_NAME.match(name), f"global attribute {name!r} is not a CF name"
        for name, var in ds.variables.items():
            assert CF_NAME.match(name)
            attrs = var.ncattrs()
            assert "long_name" in attrs and var.long_name, name
            assert "units" in attrs and var.units in UDUNITS_USED, (name, getattr(var, "units", None))
            for a in attrs:   # _FillValue: a name reserved by the netCDF conventions
                assert CF_NAME.match(a) or a == "_FillValue", (name, a)
        assert getattr(ds["time"], "axis", None) is None   # "T" needs "since" units
        assert (ds["x"].axis, ds["y"].axis) == ("X", "Y")
        assert "simulation" in ds["time"].long_name and "simulation" in ds["vel_x"].long_name
        assert ds.model_alpha == 0.07 and ds.model_polarity_mode == "shape"
        assert list(ds.domain_size) == [24.0, 24.0] and ds.seed == 4


def test_every_parameter_is_an_attribute_under_its_cf_name(output):
    s = S.loads(SCENE, {"seed": 4})
    with netCDF4.Dataset(output) as ds:
        attrs = {k: ds.getncattr(k) for k in ds.ncattrs()}
    for key, val in S.flat_items(s):
        assert "." not in key or key not in attrs
        got = attrs[param_attr(key)]
        if isinstance(val, bool):
            assert got == int(val), key
        elif isinstance(val, (int, float, str)):
            assert got == val, key
        assert read_param(attrs, key) is got


def test_old_files_with_dotted_names_are_still_read(output, tmp_path):
    """Rename the attributes back to the dotted names of older outputs: analysis reads
    them, and a resume rewrites them under the CF names without leaving both."""
    old = tmp_path / "old.nc"
    old.write_bytes(output.read_bytes())
    with netCDF4.Dataset(old, "a") as ds:
        ds.setncattr("domain.size", np.array([30.0, 24.0]))
        ds.delncattr("domain_size")
        ds.setncattr("model.lam", 1.25)
        ds.delncattr("model_lam")
    import xarray as xr
    with xr.open_dataset(old) as ds:
        assert analysis.box_size(ds) == (30.0, 24.0)
        assert read_param(ds.attrs, "model.lam") == 1.25
        assert read_param(ds.attrs, "model.alpha") == 0.07


def test_resume_of_an_old_file_replaces_the_dotted_names(tmp_path):
    f = tmp_path / "cf.toml"
    f.write_text(SCENE)
    out = tmp_path / "a.nc"
    run_scene(S.load(f), out, progress=False, png=False, quiet=True)
    with netCDF4.Dataset(out, "a") as ds:
        ds.setncattr("time.duration", 2.0)
        ds.delncattr("time_duration")
    assert main(["run", str(f), "--out", str(out), "--resume", "--no-progress", "--no-png",
                 "--set", "time.duration=3"]) == 0
    with netCDF4.Dataset(out) as ds:
        assert "time.duration" not in ds.ncattrs() and ds.time_duration == 3.0


def _cfchecker():
    try:
        from cfchecker import cfchecks  # noqa: F401  (needs the udunits2 C library)
    except (ImportError, OSError, FileNotFoundError) as exc:   # cfunits: no libudunits2
        pytest.skip(f"cfchecker unusable here ({exc}); `make test` installs libudunits2-0 "
                    "where apt-get is available")
    return cfchecks


def test_cf_checker_reports_no_errors_or_warnings(tmp_path):
    """A windowed run with the neighbour record and thinned phi: 0 errors, 0 warnings."""
    import subprocess
    import sys
    from pathlib import Path

    _cfchecker()
    f = tmp_path / "cf.toml"
    f.write_text(SCENE.replace("count = 3", "count = 6").replace("duration = 2",
                                                                 "duration = 4"))
    out = tmp_path / "cf.nc"
    assert main(["run", str(f), "--out", str(out), "--no-progress", "--no-png",
                 "--set", "output.field_every=2"]) == 0
    tables = Path(__file__).parent / "data" / "cf"
    r = subprocess.run([sys.executable, "-m", "cfchecker.cfchecks", "-v", "1.8",
                        "-s", str(tables / "cf-standard-name-table.xml"),
                        "-a", str(tables / "area-type-table.xml"),
                        "-r", str(tables / "standardized-region-list.xml"), str(out)],
                       capture_output=True, text=True, timeout=120)
    assert "ERRORS detected: 0" in r.stdout, r.stdout[-3000:] + r.stderr[-2000:]
    assert "WARNINGS given: 0" in r.stdout, r.stdout[-3000:]


def test_units_parse_with_cf_units(tmp_path):
    cf_units = pytest.importorskip("cf_units")
    f = tmp_path / "u.toml"
    f.write_text(SCENE)
    out = tmp_path / "u.nc"
    assert main(["run", str(f), "--out", str(out), "--no-progress", "--no-png"]) == 0
    with netCDF4.Dataset(out) as ds:
        for name, v in ds.variables.items():
            if "units" in v.ncattrs():
                cf_units.Unit(v.units)       # raises on a unit UDUNITS-2 does not know
