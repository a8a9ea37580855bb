"""spectralcells: multi-phase-field simulations of confluent cell monolayers
(Zhang, Mueller, Doostmohammadi & Yeomans 2020) with Fourier-space operators and
semi-implicit time stepping."""

import os

__version__ = "0.1.0"

# Threads: numba's OpenMP layer runs on the system's GNU OpenMP (libgomp.so.1), and
# pyFFTW's wheel brings a copy of its own, under another name, for FFTW's threads. Two
# runtimes keep two pools of threads: at numerics.threads = 2 on two cores each pool's
# threads, spinning after its region (300000 spins by default), took the cores the other
# pool's next region needed (a step took four times its one-thread time), and with a
# short spin every region woke sleeping threads (docs/performance.md, "Threads").
# Loading the system's libgomp into the global symbol scope before pyFFTW is imported
# makes FFTW's OpenMP calls bind to it: one pool for both, which may spin between the
# step's passes. Where that fails (no libgomp.so.1, pyFFTW already imported, or
# SPECTRALCELLS_SHARED_OPENMP=0) the two pools stay, with the short spin. libgomp reads
# GOMP_SPINCOUNT when it loads; a user's own setting (or OMP_WAIT_POLICY) wins.
SPIN_SHARED, SPIN_SEPARATE = "100000", "10000"


def _share_openmp() -> bool:
    """Load libgomp.so.1 globally, before pyFFTW, so that FFTW and numba share it."""
    import ctypes
    import sys

    if os.environ.get("SPECTRALCELLS_SHARED_OPENMP", "1") == "0" or "pyfftw" in sys.modules:
        return False
    try:
        ctypes.CDLL("libgomp.so.1", mode=ctypes.RTLD_GLOBAL)
    except OSError:
        return False
    return True


_user_spin = "GOMP_SPINCOUNT" in os.environ
os.environ.setdefault("GOMP_SPINCOUNT", SPIN_SHARED)     # read as libgomp loads, below
SHARED_OPENMP = _share_openmp()
if not SHARED_OPENMP and not _user_spin:
    os.environ["GOMP_SPINCOUNT"] = SPIN_SEPARATE

from .scene import Scene, SceneError, load, loads  # noqa: E402,F401
