"""Observers: everything that watches a run. The stepping loop knows none of them.

- :class:`NetCDFWriter` appends frames to one netCDF4 file as the run goes, a block of
  frames at a time and always before a checkpoint, so a stopped run keeps every frame
  (a killed one every frame up to its checkpoint, from which it resumes).
- :class:`ProgressBar` shows a tqdm bar on long runs.
- :class:`DivergenceGuard` (defined in :mod:`spectralcells.guards`, re-exported here)
  stops a run that went wrong with a message instead of writing garbage.
- Checkpoints and clean stops on signals live in :mod:`spectralcells.checkpoint`.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from . import __version__
from .guards import DivergenceGuard, SimulationDiverged  # noqa: F401  (re-exported)
from .ncattrs import param_attr
from .scene import flat_items, to_toml
from .simulation import Frame, Observer

# The model is solved in dimensionless simulation units (lengths in the units of
# domain.size, times in those of time.dt), so every unit is "1" for UDUNITS and the
# long_name says which simulation unit a value is in.
SIM_UNITS = ("dimensionless simulation units of the phase-field model: lengths in the "
             "units of domain.size and domain.spacing, times in those of time.dt, "
             "energies in those of the free-energy coefficients (Zhang et al. 2020)")

SERIES_ATTRS = {
    "com_x": ("centre of mass x (periodic circular mean of phi), simulation length", "1"),
    "com_y": ("centre of mass y (periodic circular mean of phi), simulation length", "1"),
    "vel_x": ("centre-of-mass velocity x, simulation length per simulation time", "1"),
    "vel_y": ("centre-of-mass velocity y, simulation length per simulation time", "1"),
    "theta": ("polarity angle, in (-pi, pi]", "rad"),
    "area": ("cell area int phi^2, simulation length squared", "1"),
    "D_xx": ("deformation tensor xx component, -1/2 int (phi_x^2 - phi_y^2)", "1"),
    "D_xy": ("deformation tensor xy component, -int phi_x phi_y", "1"),
}


class NetCDFWriter(Observer):
    """One netCDF4 file per run.

    Dimensions ``time`` (unlimited), ``cell``, ``y``, ``x``; ``phi(time, cell, y, x)``
    (``output.dtype``, zlib-compressed); per-cell series ``(time, cell)``;
    ``free_energy(time)``. With ``output.field_every = k > 1`` the fields are written on
    every k-th frame and the last one only, on their own time coordinate:
    ``phi(time_phi, cell, y, x)`` with ``time_phi`` the times of those frames (no NaN
    frames: ``ds.phi.isel(time_phi=-1)`` is the final state).
    Global attributes hold every parameter (``model_alpha`` ...: CF names have no dots,
    :mod:`spectralcells.ncattrs`), ``scene_toml``, and a CF ``history`` with one line
    per run or resume (``history``: this one's line). Units follow CF-1.8 (UDUNITS):
    "1" for the dimensionless simulation units, "rad" for angles.

    Frames are held in memory and written a block at a time (:meth:`flush`: at most
    :attr:`block_frames` frames or :attr:`flush_seconds` of wall time, each variable in
    one call, ``time`` last, then a sync), and always on the frame before a checkpoint,
    on the last frame and when the run stops for any reason (:meth:`finish`). Written
    and synced frame by frame, the paper's monolayer sampled every 10 steps spent 2-3 ms
    a frame in netCDF calls, about 3 % of its run; a run killed outright
    (SIGKILL) loses at most the frames after its last checkpoint, which ``--resume``
    computes again.

    Frame ``k`` is the state at step ``start_step + k * every`` (``start_step``, a global
    attribute, is the step the file began at), so a resumed run (``mode="a"``) writes
    each frame at its own index: frames written after the checkpoint it resumes from
    are overwritten with the same values, not appended twice. Within a frame ``time``
    is written last, so a frame whose ``time`` is missing (the fill value) was cut
    short. ``guard`` (a :class:`DivergenceGuard`) checks a frame before it is written,
    so that only good frames reach the file. ``accuracy`` (a
    :class:`spectralcells.accuracy.AccuracyGuard`) measures the step error on its frames
    before they are written; ``step_error(time)`` holds it there (NaN on the others).
    """

    #: frames held in memory before they are written (:meth:`flush`), and the longest
    #: wall time they are held
    block_frames = 50
    flush_seconds = 5.0

    def __init__(self, path, scene, every: int, mode: str = "w", guard=None,
                 history: str | None = None, accuracy=None):
        self.path = Path(path)
        self.scene = scene
        self.every = every
        self.mode = mode
        self.guard = guard
        self.accuracy = accuracy
        self.history = history
        self.ds = None
        self.frames = 0
        self.start_step = 0
        self.contacts = None
        self.stop = None
        self.pending = []           # frames held for the next flush
        self.flushed = time.perf_counter()
        self.substeps_seen = 0      # sim.substeps["extra"] at the last frame

    def start(self, sim, state, total_steps):
        import netCDF4

        self.stop = state.step + total_steps
        self.path.parent.mkdir(parents=True, exist_ok=True)
        g, o, n = sim.grid, self.scene.output, sim.n
        if o.contacts and n > 1:
            from .contacts import ContactRecord

            self.contacts = ContactRecord(o.contact_min, self.scene.model.lam, g.shape, g.dA)
        if self.mode == "a" and self.path.exists():
            self.ds = netCDF4.Dataset(self.path, "a")
            self.frames = len(self.ds.dimensions["time"])
            self.start_step = int(getattr(self.ds, "start_step", 0))
            # a longer time.duration on resume: keep the file's parameters truthful
            self.ds.scene_toml = to_toml(self.scene)
            _write_params(self.ds, self.scene)
            if self.history:
                old = getattr(self.ds, "history", "")
                self.ds.history = (old + "\n" if old else "") + self.history
            self._create_step_error(self.ds)   # an older file, or one run without it
            self._create_substeps(self.ds)
            self.ds.sync()
            return
        self.start_step = state.step
        ds = netCDF4.Dataset(self.path, "w", format="NETCDF4")
        self.ds = ds
        ds.createDimension("time", None)
        ds.createDimension("cell", n)
        ds.createDimension("y", g.ny)
        ds.createDimension("x", g.nx)
        t = ds.createVariable("time", "f8", ("time",))
        # no axis = "T": CF takes a T axis for calendar time, which needs "since" units
        t.units, t.long_name, t.comment = "1", "time, simulation time", SIM_UNITS
        for name, vals, axis in (("x", g.x, "X"), ("y", g.y, "Y")):
            v = ds.createVariable(name, "f8", (name,))
            v[:] = vals
            v.units, v.long_name, v.axis = "1", f"position {name}, simulation length", axis
            v.comment = SIM_UNITS
        c = ds.createVariable("cell", "i4", ("cell",))
        c[:] = np.arange(n)
        c.long_name, c.units = "cell index", "1"
        if o.fields:
            dtype = "f4" if o.dtype == "float32" else "f8"
            tdim = "time"
            if o.field_every > 1:
                tdim = "time_phi"
                ds.createDimension(tdim, None)
                tp = ds.createVariable(tdim, "f8", (tdim,))
                tp.units, tp.comment = "1", SIM_UNITS
                tp.long_name = (f"time of the phi frames (every {o.field_every}th output "
                                "time and the last), simulation time")
            phi = ds.createVariable("phi", dtype, (tdim, "cell", "y", "x"), zlib=o.compress,
                                    complevel=4, shuffle=True,
                                    chunksizes=(1, min(n, 16), g.ny, g.nx),
                                    fill_value=np.nan)
            phi.long_name, phi.units = "phase field of each cell", "1"
            phi.field_every = o.field_every
        for name, (long, units) in SERIES_ATTRS.items():
            v = ds.createVariable(name, "f8", ("time", "cell"), zlib=o.compress)
            v.long_name, v.units = long, units
        fe = ds.createVariable("free_energy", "f8", ("time",))
        fe.long_name, fe.units = "total free energy F, simulation energy", "1"
        fe.comment = SIM_UNITS
        if self.contacts is not None:
            self.contacts.create(ds)
        self._create_step_error(ds)
        self._create_substeps(ds)
        ds.title = f"spectralcells run of scene {self.scene.name!r}"
        ds.Conventions = "CF-1.8"
        ds.source = f"spectralcells {__version__}"
        ds.references = ("Zhang, Mueller, Doostmohammadi & Yeomans (2020), "
                         "multi-phase-field model of confluent cell monolayers")
        ds.comment = ("every scene parameter is a global attribute named by its key with "
                      "underscores (model.alpha -> model_alpha); scene_toml holds the "
                      "resolved scene file")
        if self.history:
            ds.history = self.history
        ds.scene_toml = to_toml(self.scene)
        ds.start_step = np.int64(self.start_step)
        _write_params(ds, self.scene)
        ds.sync()

    def _create_step_error(self, ds):
        if self.accuracy is None or "step_error" in ds.variables:
            return
        v = ds.createVariable("step_error", "f8", ("time",), fill_value=np.nan)
        v.long_name = ("time-stepping error estimate by step doubling, relative L2 of phi "
                       "per simulation time")
        v.units = "1"
        v.comment = (f"measured every {self.accuracy.period} steps, NaN on the other frames; "
                     "see spectralcells.accuracy")

    def _create_substeps(self, ds):
        if not self.scene.time.max_displacement or "substeps" in ds.variables:
            return
        v = ds.createVariable("substeps", "i4", ("time",), fill_value=-1)
        v.long_name = ("extra steps taken since the previous frame to hold "
                       "time.max_displacement (a step of dt beyond it taken as m "
                       "sub-steps counts m - 1)")
        v.units = "1"

    def frame_index(self, step: int) -> int:
        return (step - self.start_step) // max(1, self.every)

    def _write_phi(self, var, k, frame):
        """``phi`` of frame ``k`` on the whole box. With per-cell windows the box fields
        are built a block of cells at a time (at most about 64 MB), so that the output
        of a large layer never holds cells x box values in memory."""
        geo, phi, origin = frame.sim.geometry, frame.phi, frame.state.origin
        n = phi.shape[0]
        block = max(1, (64 << 20) // (var.dtype.itemsize * geo.grid.nx * geo.grid.ny))
        for i in range(0, n, block):
            j = min(n, i + block)
            var[k, i:j] = geo.to_box(phi, origin, var.dtype, cells=slice(i, j))

    def __call__(self, frame: Frame):
        if self.guard is not None:
            self.guard.check(frame)
        if self.accuracy is not None:
            self.accuracy.check(frame)
        ds = self.ds
        k = self.frame_index(frame.step)
        rec = {"k": k, "time": frame.time, "free_energy": frame.free_energy(),
               "series": {name: np.array(vals, dtype=np.float64)   # a copy: the state moves on
                          for name, vals in frame.series().items()}}
        if self.accuracy is not None:
            rec["step_error"] = self.accuracy.estimate_at(frame.step)
        if "substeps" in ds.variables:
            extra = frame.sim.substeps["extra"]
            rec["substeps"] = extra - self.substeps_seen
            self.substeps_seen = extra
        if self.contacts is not None and "contact_start" in ds.variables:
            rec["contacts"] = self.contacts.pairs(ds, k, frame)
        if "phi" in ds.variables:
            fe = max(1, self.scene.output.field_every)
            if ds["phi"].dimensions[0] == "time":   # every frame, or an older thinned file
                if k % fe == 0:
                    self._write_phi(ds["phi"], k, frame)
            elif k % fe == 0 or frame.step == self.stop:
                # each phi frame at its own index (a resume rewrites, never appends):
                # the final frame of a run takes the slot the next k-th frame would
                j = k // fe + (k % fe != 0)
                self._write_phi(ds["phi"], j, frame)
                ds["time_phi"][j] = frame.time
        if self.pending and self.pending[-1]["k"] != k - 1:
            self.flush()                   # the block's frames must be consecutive
        self.pending.append(rec)
        self.frames = max(self.frames, k + 1)
        ck, every = self.scene.checkpoint_every, max(1, self.every)
        # a checkpoint before the next frame (at a step in [step, step + every)) follows
        # this frame: its frames must be in the file first
        step = frame.step
        before_checkpoint = ck > 0 and (step + every - 1) // ck > (step - 1) // ck
        if (len(self.pending) >= self.block_frames or step == self.stop or before_checkpoint
                or time.perf_counter() - self.flushed >= self.flush_seconds):
            self.flush()

    def flush(self) -> None:
        """Write the frames held since the last flush, each variable in one call and
        ``time`` last, and sync the file."""
        ds, recs = self.ds, self.pending
        if not recs:
            return
        k0, k1 = recs[0]["k"], recs[-1]["k"] + 1
        for name in recs[0]["series"]:
            ds[name][k0:k1, :] = np.stack([r["series"][name] for r in recs])
        ds["free_energy"][k0:k1] = np.array([r["free_energy"] for r in recs])
        if "step_error" in recs[0]:
            ds["step_error"][k0:k1] = np.array([r["step_error"] for r in recs])
        if "substeps" in recs[0]:
            ds["substeps"][k0:k1] = np.array([r["substeps"] for r in recs])
        if "contacts" in recs[0]:
            self.contacts.write(ds, [r["contacts"] for r in recs])
        ds["time"][k0:k1] = np.array([r["time"] for r in recs])
        ds.sync()
        self.pending = []
        self.flushed = time.perf_counter()

    def finish(self, sim, state):
        if self.ds is not None and self.ds.isopen():
            try:
                self.flush()      # every frame that passed the guards, whatever stopped the run
            finally:
                self.ds.close()


def _write_params(ds, scene) -> None:
    """Every parameter of ``scene`` as a global attribute under its CF name; the dotted
    name of an older file (appended to on resume) is removed, so a file never holds
    two values of one parameter."""
    for key, val in flat_items(scene):
        if key in ds.ncattrs():
            ds.delncattr(key)
        ds.setncattr(param_attr(key), _attr(val))


def _attr(val):
    if isinstance(val, bool):
        return int(val)
    if isinstance(val, (int, float, str)):
        return val
    if isinstance(val, tuple) and all(isinstance(v, (int, float)) for v in val) and val:
        return np.asarray(val, dtype=float)
    return repr(val)


class ProgressBar(Observer):
    """A tqdm bar over the steps of a run; silent when stderr is not a terminal
    unless ``force=True``."""

    def __init__(self, every: int = 10, desc: str = "run", force: bool = False):
        self.every = every
        self.desc = desc
        self.force = force
        self.bar = None

    def start(self, sim, state, total_steps):
        from tqdm.auto import tqdm

        self.first = state.step
        self.last = state.step
        disable = not (self.force or sys.stderr.isatty())
        self.bar = tqdm(total=total_steps, desc=self.desc, unit="step", disable=disable,
                        dynamic_ncols=True)

    def __call__(self, frame):
        self.bar.update(frame.step - self.last)
        self.last = frame.step
        self.bar.set_postfix(t=f"{frame.time:.1f}", refresh=False)

    def finish(self, sim, state):
        if self.bar is not None:
            self.bar.update(state.step - self.last)
            self.bar.close()
