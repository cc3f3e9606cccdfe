"""The test tiers (test/README.md): what each needs installed, and a module that skips for want of it.

Imported by test/conftest.py and the tier folders' conftest.py files (test/ is on sys.path).
"""

from __future__ import annotations

import importlib

import pytest

#: the tier folders of test/, each also the marker its tests get
TIERS = ("ros", "cluster", "system")

#: what a test of a tier (or carrying its marker) needs importable, and where it comes from
TIER_MODULES = {
    "ros": (("rclpy", "sensor_msgs"), "the ROS 2 wheels: pip install -r requirements-ros.txt"),
    "cluster": (("dask", "distributed"), "Dask: pip install dask distributed"),
}

_missing: dict[str, str | None] = {}


def missing(tier: str) -> str | None:
    """Why the tests of ``tier`` (or marked with it) cannot run here, or None (asked once)."""
    if tier not in _missing:
        modules, source = TIER_MODULES[tier]
        _missing[tier] = None
        for module in modules:
            try:
                importlib.import_module(module)
            except ImportError as exc:
                _missing[tier] = f"the {tier} tier needs {module}, not importable here ({exc}); install {source}"
                break
    return _missing[tier]


class SkippedModule(pytest.Module):
    """A test file of a tier whose packages are missing: reported skipped, with the reason, and
    never imported (its imports would fail)."""

    reason = ""

    def collect(self):
        raise pytest.skip.Exception(self.reason, allow_module_level=True)


def skip_module_without(tier: str, module_path, parent):
    """For a tier folder's ``pytest_pycollect_makemodule``: a SkippedModule where ``tier`` cannot
    run, else None (the usual module)."""
    why = missing(tier)
    if why is None:
        return None
    module = SkippedModule.from_parent(parent, path=module_path)
    module.reason = why
    return module
