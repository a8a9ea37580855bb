"""The neighbour graph, recorded while a run goes.

The rearrangement rate (Fig. 4c,d of the paper) needs the neighbours of every cell at
every sampling time. Computed afterwards, that means keeping a ``(cell, y, x)`` frame of
``phi`` per sample: 11 MB per frame for the paper's 233 cells, some 30 GB for a full
protocol sampled every 10 time units. Computed during the run, it is a few hundred
``(i, j, l_ij)`` triples per frame, about 10 kB.

The contact length of a pair is ``l_ij = (12/lam) int phi_i^2 phi_j^2``
(:func:`spectralcells.analysis.contact_lengths` documents why 12/lam). Only points where
both fields exceed :data:`TAIL` contribute here: below it, ``phi_i^2 phi_j^2 < TAIL^2``
at every point, and the tails of a relaxed layer add less than 5e-3 to any ``l_ij``
(``tests/test_contacts.py`` measures the difference to the full integral). Pairs with
``l_ij >= output.contact_min`` are written, so a neighbour criterion with thresholds at
or above ``contact_min`` can be applied afterwards (the default criterion switches on at
0.3 and off at 0.15; ``contact_min`` defaults to 0.05).

In the netCDF file the record is a ragged array along the dimension ``contact``:
``contact_i``, ``contact_j`` (``i < j``) and ``contact_length`` per recorded pair, and per
frame ``contact_start`` (offset of the frame's first pair) and ``contact_count``. A
resumed run rewrites the frames after its checkpoint at the same offsets with the same
values, so the record stays bit-identical to an uninterrupted run's.
"""
from __future__ import annotations

import numpy as np

from . import kernels as _kernels

TAIL = 0.004         # points where either field is below this do not contribute
MAX_OVER_POINT = 16  # cells above TAIL over one grid point (more are counted as dropped)
MAX_PARTNERS = 256   # partners of one cell, a power of two (more are counted as dropped;
                     # on the whole box the adhesion imprint gives every cell weak partners)


if _kernels.AVAILABLE:
    from numba import njit

    @njit(cache=True, nogil=True)
    def _pair_sums(phi, oy, ox, NY, NX, thr, cnt, occ, val, part, acc):
        """``acc[i, s] = sum_x phi_i^2 phi_j^2`` for ``j = part[i, s] > i`` over points
        where both exceed ``thr``; windows at origins ``(oy, ox)`` on the ``NY x NX``
        grid (the box: origins 0, windows the box). Returns the dropped entries."""
        n, wy, wx = phi.shape
        K = occ.shape[2]
        S = part.shape[1]
        cnt[:, :] = 0
        part[:, :] = -1
        acc[:, :] = 0.0
        dropped = 0
        for i in range(n):
            for j in range(wy):
                gj = oy[i] + j
                if gj >= NY:
                    gj -= NY
                for k in range(wx):
                    f = phi[i, j, k]
                    if f > thr:
                        gk = ox[i] + k
                        if gk >= NX:
                            gk -= NX
                        m = cnt[gj, gk]
                        if m < K:
                            occ[gj, gk, m] = i
                            val[gj, gk, m] = f * f
                            cnt[gj, gk] = m + 1
                        else:   # full: keep the K largest values
                            dropped += 1
                            s_min = 0
                            for s in range(1, K):
                                if val[gj, gk, s] < val[gj, gk, s_min]:
                                    s_min = s
                            if f * f > val[gj, gk, s_min]:
                                occ[gj, gk, s_min] = i
                                val[gj, gk, s_min] = f * f
        for gj in range(NY):
            for gk in range(NX):
                m = cnt[gj, gk]
                for a in range(m):
                    ia = occ[gj, gk, a]
                    for b in range(a + 1, m):
                        ib = occ[gj, gk, b]
                        i, jj = (ia, ib) if ia < ib else (ib, ia)
                        p = val[gj, gk, a] * val[gj, gk, b]
                        # open addressing on j: a few probes whatever the partner count
                        s = (jj * 40503) & (S - 1)
                        for _ in range(S):
                            q = part[i, s]
                            if q == jj:
                                acc[i, s] += p
                                break
                            if q == -1:
                                part[i, s] = jj
                                acc[i, s] = p
                                break
                            s = (s + 1) & (S - 1)
                        else:
                            dropped += 1
        return dropped


def contact_pairs(phi, origin, box_shape, dA, lam, contact_min, work=None):
    """``(i, j, l)`` of the pairs with ``l_ij >= contact_min``, ``i < j``, sorted.

    ``phi``: the cells' fields on their grid ``(cell, wy, wx)``; ``origin``: the
    windows' origins ``(cell, 2)`` on the box of shape ``box_shape`` (``None``: the
    fields are on the box). Also returns the number of entries that did not fit the
    per-point or per-cell tables (0 in any healthy layer). ``work``: a dict that keeps
    the tables from one call to the next (the kernel resets what it reads), so that a
    run's frames do not allocate and fault in 2 MB each."""
    n = phi.shape[0]
    NY, NX = box_shape
    if origin is None:
        origin = np.zeros((n, 2), np.int64)
    scale = 12.0 * dA / lam
    if not _kernels.AVAILABLE:
        return _contact_pairs_numpy(phi, origin, box_shape, scale, contact_min)
    work = {} if work is None else work
    if work.get("shape") != (n, NY, NX):
        # only the first cnt[y, x] entries of occ and val are read, and the kernel
        # zeroes cnt and resets part and acc: none needs zeros here
        work.update(shape=(n, NY, NX), cnt=np.empty((NY, NX), np.int32),
                    occ=np.empty((NY, NX, MAX_OVER_POINT), np.int32),
                    val=np.empty((NY, NX, MAX_OVER_POINT), np.float64),
                    part=np.empty((n, MAX_PARTNERS), np.int32),
                    acc=np.empty((n, MAX_PARTNERS), np.float64))
    cnt, occ, val, part, acc = (work[k] for k in ("cnt", "occ", "val", "part", "acc"))
    dropped = _pair_sums(phi, np.ascontiguousarray(origin[:, 0]),
                         np.ascontiguousarray(origin[:, 1]), NY, NX, TAIL, cnt, occ, val,
                         part, acc)
    acc *= scale
    keep = (part >= 0) & (acc >= contact_min)
    i = np.nonzero(keep)[0].astype(np.int32)
    j = part[keep].astype(np.int32)
    l = acc[keep]
    order = np.lexsort((j, i))
    return i[order], j[order], l[order], int(dropped)


def _contact_pairs_numpy(phi, origin, box_shape, scale, contact_min):
    """The same without numba: the full integrals on the box, a block of cells at a
    time (no truncation at :data:`TAIL`)."""
    n, wy, wx = phi.shape
    NY, NX = box_shape
    rows = (origin[:, 0, None] + np.arange(wy)) % NY
    cols = (origin[:, 1, None] + np.arange(wx)) % NX
    p2 = np.zeros((n, NY * NX))
    flat = (rows[:, :, None] * NX + cols[:, None, :]).reshape(n, -1)
    np.put_along_axis(p2, flat, (np.asarray(phi, float) ** 2).reshape(n, -1), axis=1)
    c = (p2 @ p2.T) * scale
    i, j = np.nonzero(np.triu(c >= contact_min, k=1))
    return i.astype(np.int32), j.astype(np.int32), c[i, j], 0


class ContactRecord:
    """Writes the neighbour graph of each frame into the run's netCDF file (module
    docstring); used by :class:`spectralcells.observers.NetCDFWriter`."""

    def __init__(self, contact_min: float, lam: float, box_shape, dA):
        self.contact_min = float(contact_min)
        self.lam = float(lam)
        self.box_shape = tuple(box_shape)
        self.dA = float(dA)
        self.dropped = 0
        self.work = {}          # contact_pairs' tables, kept between frames
        self.next = None        # (frame, offset of its first pair) after the last record

    def create(self, ds):
        ds.createDimension("contact", None)
        for name, dtype, long in (
                ("contact_i", "i4", "first cell of a recorded pair (i < j)"),
                ("contact_j", "i4", "second cell of a recorded pair"),
                ("contact_length", "f4", "contact length l_ij = (12/lam) int phi_i^2 "
                                         "phi_j^2 of a recorded pair")):
            v = ds.createVariable(name, dtype, ("contact",), zlib=True)
            v.long_name = long
            v.units = "1"
        s = ds.createVariable("contact_start", "i8", ("time",))
        s.long_name = "offset of the frame's first pair along the contact dimension"
        s.units = "1"
        c = ds.createVariable("contact_count", "i4", ("time",))
        c.long_name = "number of pairs recorded in the frame"
        c.units = "1"
        ds.contact_min = self.contact_min
        ds.contact_tail = TAIL

    def pairs(self, ds, k, frame):
        """Frame ``k``'s record ``(k, start, i, j, l)``: its pairs and the offset of its
        first along the ``contact`` dimension, the end of frame ``k - 1``'s (kept from
        the last call; after a resume read from ``ds``, the file written to)."""
        i, j, l, dropped = contact_pairs(frame.phi, frame.state.origin, self.box_shape, self.dA,
                                         self.lam, self.contact_min, self.work)
        self.dropped += dropped
        if self.next is not None and self.next[0] == k:
            start = self.next[1]
        elif k > 0:                  # the first frame after a resume: from the file
            start = int(ds["contact_start"][k - 1]) + int(ds["contact_count"][k - 1])
        else:
            start = 0
        self.next = (k + 1, start + i.size)
        return k, start, i, j, l.astype(np.float32)

    def write(self, ds, records):
        """Write consecutive frames' records (:meth:`pairs`) into ``ds``, each variable
        in one call."""
        if not records:
            return
        k0, s0 = records[0][0], records[0][1]
        i = np.concatenate([r[2] for r in records])
        if i.size:
            ds["contact_i"][s0:s0 + i.size] = i
            ds["contact_j"][s0:s0 + i.size] = np.concatenate([r[3] for r in records])
            ds["contact_length"][s0:s0 + i.size] = np.concatenate([r[4] for r in records])
        ds["contact_start"][k0:k0 + len(records)] = np.array([r[1] for r in records], np.int64)
        ds["contact_count"][k0:k0 + len(records)] = np.array([r[2].size for r in records],
                                                             np.int32)


def read(ds, t_min=None):
    """The record of a dataset as ``(time, frames)``: ``frames`` a list of ``(i, j, l)``
    arrays, one per frame at and after ``t_min`` (``None`` when the file has no
    record)."""
    if "contact_start" not in ds:
        return None
    t = ds.time.values
    start = np.nan_to_num(np.asarray(ds.contact_start.values, float), nan=-1).astype(np.int64)
    count = np.nan_to_num(np.asarray(ds.contact_count.values, float), nan=-1).astype(np.int64)
    ok = np.isfinite(t) & (count >= 0) & (start >= 0)
    if t_min is not None:
        ok &= t >= t_min
    idx = np.nonzero(ok)[0]
    if idx.size == 0:
        return t[idx], []
    lo, hi = int(start[idx[0]]), int(start[idx[-1]] + count[idx[-1]])
    ci = ds.contact_i.values[lo:hi] if hi > lo else np.zeros(0, np.int32)
    cj = ds.contact_j.values[lo:hi] if hi > lo else np.zeros(0, np.int32)
    cl = ds.contact_length.values[lo:hi] if hi > lo else np.zeros(0, np.float32)
    frames = []
    for k in idx:
        a, b = int(start[k]) - lo, int(start[k] + count[k]) - lo
        frames.append((ci[a:b], cj[a:b], cl[a:b].astype(np.float64)))
    return t[idx], frames
