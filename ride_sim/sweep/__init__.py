"""Design studies: ``ride-sim sweep`` over models, roads, speeds, controllers and parameters.

- :mod:`ride_sim.sweep.spec`: the sweep file (YAML) -> a :class:`SweepSpec` and its cases;
- :mod:`ride_sim.sweep.check`: :func:`load_sweep`, the file read and checked before any work;
- :mod:`ride_sim.sweep.evaluate`: one chunk of cases, run where it lands (a Dask worker or this
  process), roads generated there;
- :mod:`ride_sim.sweep.results`: the Parquet result, written incrementally, keyed by case content, merged streaming;
- :mod:`ride_sim.sweep.runner`: the run on Dask (``distributed.LocalCluster`` or a scheduler);
- :mod:`ride_sim.sweep.report`: ``ride-sim sweep report`` (Pareto front, axis effects, best designs);
- :mod:`ride_sim.sweep.optimise`: ``ride-sim sweep optimise`` (Optuna ask-and-tell on the cluster);
- :mod:`ride_sim.sweep.sobol`: ``ride-sim sweep sobol`` (SALib's Sobol indices of the range axes);
- :mod:`ride_sim.sweep.export`: ``ride-sim sweep export`` (an xarray Dataset, netCDF);
- the commands ``ride-sim sweep check | run | report | best | optimise | sobol | export`` are in
  :mod:`ride_sim.cli.sweep`.

The format is documented in ``docs/SWEEPS.md``.
"""

from ride_sim.sweep.check import load_sweep
from ride_sim.sweep.spec import Case, SweepSpec

__all__ = ["Case", "SweepSpec", "load_sweep"]
