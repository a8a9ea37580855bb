"""Opening a run's output for the verbs that read one (``plot``, ``analyze``), with the
same contract as ``run``: anything wrong with the file or the options is a one-line
:class:`SceneError` (exit 2), never a traceback.

The checks, in order: the path exists and is a file; it is a netCDF file that opens
(a truncated or damaged one does not); it has the layout ``spectralcells run``
writes (``time``, ``cell``, ``x``, ``y``, the per-cell series); it holds at least one
complete frame (a run whose guards rejected its first frame used to leave a file
without any). Frame indices are checked against what the file holds.
"""
from __future__ import annotations

from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .scene import SceneError

REQUIRED = ("time", "x", "y", "com_x", "com_y", "vel_x", "vel_y", "theta", "area")


def open_output(path, need_phi: bool = False):
    """The dataset at ``path`` (an open :class:`xarray.Dataset`, the caller closes it),
    checked as the module says; ``need_phi``: it must also hold ``phi`` frames."""
    import xarray as xr

    p = Path(path)
    name = repr(str(p))
    if p.is_dir():
        raise SceneError(f"dataset {name} is a directory: give the .nc file written by "
                         "spectralcells run")
    if not p.is_file():
        raise SceneError(f"dataset {name} does not exist")
    with open(p, "rb") as fh:
        magic = fh.read(8)
    if not (magic.startswith(b"\x89HDF") or magic.startswith(b"CDF")):
        raise SceneError(f"dataset {name} is not a netCDF file")
    try:
        ds = xr.open_dataset(p)
    except Exception as exc:   # HDF errors, truncation, decoding: all mean unusable
        raise SceneError(f"dataset {name} is truncated or damaged and cannot be read "
                         f"({type(exc).__name__}: {_first_line(exc)})") from None
    try:
        missing = [v for v in REQUIRED if v not in ds.variables]
        if missing or "cell" not in ds.dims:
            raise SceneError(f"dataset {name} was not written by spectralcells run (it has no "
                             f"{missing[0] if missing else 'cell'!r} variable)")
        if ds.sizes["time"] == 0 or ds.sizes["cell"] == 0:
            raise SceneError(f"dataset {name} holds no frames (the run that wrote it stopped "
                             "before its first frame)")
        if need_phi and "phi" not in ds.variables:
            raise SceneError(f"dataset {name} has no phi fields (it was run with "
                             "output.fields = false)")
        try:
            t = np.asarray(ds["time"].values, dtype=float)
            ok = np.isfinite(t).all()
        except Exception as exc:   # a chunk that fails to decompress: truncated
            raise SceneError(f"dataset {name} is truncated or damaged and cannot be read "
                             f"({type(exc).__name__}: {_first_line(exc)})") from None
        if not ok:
            raise SceneError(f"dataset {name} has frames without a time (a run killed while "
                             "writing): continue it with spectralcells run --resume")
    except BaseException:
        ds.close()
        raise
    return ds


@contextmanager
def read_errors(path):
    """Turn a failure to read data that the header promised (a file truncated after its
    header: netCDF raises RuntimeError "NetCDF: HDF error") into a one-line error."""
    try:
        yield
    except (RuntimeError, OSError) as exc:
        if isinstance(exc, OSError) and exc.filename and Path(exc.filename) != Path(path):
            raise                # another file (a figure being written): not the dataset's
        raise SceneError(f"dataset {str(path)!r} is truncated or damaged and cannot be read "
                         f"({type(exc).__name__}: {_first_line(exc)})") from None


def _first_line(exc) -> str:
    text = str(exc).strip().splitlines()
    return text[0] if text else "no detail"


def field_times(ds, t_min=None) -> np.ndarray:
    """Indices into ``ds.time`` of the times at and after ``t_min`` that carry a
    complete ``phi`` frame (``output.field_every`` thins them: ``phi`` is then on its
    own time coordinate ``time_phi``; files written before that hold NaN frames)."""
    if "phi" not in ds:
        raise ValueError("dataset has no phi: run with output.fields = true to compute "
                         "neighbours, rearrangements and velocity fields")
    t = ds.time.values
    if "time_phi" in ds.phi.dims:
        tp = ds.time_phi.values
        ok = np.isin(t, tp[np.isfinite(tp)])
    else:
        ok = np.isfinite(ds.phi.isel(cell=0, y=0, x=0).values)
    if t_min is not None:
        ok &= t >= t_min
    return np.nonzero(ok)[0]


def phi_frames(ds) -> np.ndarray:
    """Indices into ``ds.time`` of the frames that carry a complete ``phi``."""
    return field_times(ds)


def check_time_index(ds, k: int | None, option: str = "--time-index") -> int | None:
    """``k`` as a non-negative index into ``ds.time`` that carries ``phi`` (``None``
    stays ``None``: the last such frame)."""
    if k is None:
        if phi_frames(ds).size == 0:
            raise SceneError("dataset holds no complete phi frame to draw")
        return None
    n = ds.sizes["time"]
    if not -n <= k < n:
        raise SceneError(f"{option} {k} is out of range: the dataset has {n} frames "
                         f"(0 to {n - 1}, or -{n} to -1 from the end)")
    k = k % n
    have = phi_frames(ds)
    if k not in have:
        near = have[np.argmin(np.abs(have - k))] if have.size else None
        hint = f"; the nearest one is {near}" if near is not None else ""
        raise SceneError(f"{option} {k} has no phi frame (output.field_every thins them)"
                         f"{hint}")
    return int(k)


def positive(value, option: str, integer: bool = True):
    """Refuse an option that must be positive (``--fps 0``)."""
    if value is not None and not value > 0:
        raise SceneError(f"{option} must be a positive {'integer' if integer else 'number'}, "
                         f"got {value}")
    return value


def finite(value, option: str):
    if value is not None and not np.isfinite(value):
        raise SceneError(f"{option} must be a finite number, got {value}")
    return value


def writable_file(path, option: str) -> Path:
    """An output path that can be created: not a directory, in a folder that exists."""
    p = Path(path)
    if p.is_dir():
        raise SceneError(f"{option} {str(p)!r} is a directory: give a file name")
    folder = p.parent if str(p.parent) else Path(".")
    if not folder.is_dir():
        raise SceneError(f"{option} {str(p)!r}: folder {str(folder)!r} does not exist")
    return p
