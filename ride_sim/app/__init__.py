"""Applications on top of the core and the libraries: the co-simulation, the seed experiments,
reports, hardware comparison, offline bags and resource limits (docs/ARCHITECTURE.md)."""
