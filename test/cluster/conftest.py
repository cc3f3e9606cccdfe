"""The cluster tier: tests that start Dask clusters, local or as scheduler and worker processes
(test/README.md). Without Dask every file here is reported skipped, with the reason, and none is
imported. Its tests get the ``cluster`` marker (test/conftest.py)."""

from tiers import skip_module_without


def pytest_pycollect_makemodule(module_path, parent):
    return skip_module_without("cluster", module_path, parent)
