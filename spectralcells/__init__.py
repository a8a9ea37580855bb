"""spectralcells: multi-phase-field simulations of confluent cell monolayers
(Zhang, Mueller, Doostmohammadi & Yeomans 2020) with Fourier-space operators and
semi-implicit time stepping."""

__version__ = "0.1.0"

from .scene import Scene, SceneError, load, loads  # noqa: E402,F401
