"""spectralcells: multi-phase-field simulations of confluent cell monolayers
(Zhang, Mueller, Doostmohammadi & Yeomans 2020) with Fourier-space operators and
semi-implicit time stepping."""

import os

__version__ = "0.1.0"

# Two GNU OpenMP runtimes share the process: pyFFTW's wheel brings its own (FFTW's
# threads) and numba's OpenMP layer loads the system's. Each keeps its threads spinning
# for a while after a parallel region (300000 spins by default), so at
# numerics.threads = 2 on two cores one runtime's spinning threads took the cores the
# other's next region needed, and a step took four times its one-thread time. A short
# spin keeps most of the gain of not sleeping between the step's passes
# (docs/performance.md, "Threads"). libgomp reads this when it is loaded, i.e. before
# pyFFTW's import below; a user's own setting (or OMP_WAIT_POLICY) wins.
os.environ.setdefault("GOMP_SPINCOUNT", "10000")

from .scene import Scene, SceneError, load, loads  # noqa: E402,F401
