"""The ROS tier: tests that spin ROS 2 nodes or need rclpy (test/README.md). Without the ROS 2
wheels every file here is reported skipped, with the reason, and none is imported (they import
rclpy, or modules that do). Its tests get the ``ros`` marker (test/conftest.py)."""

from tiers import skip_module_without


def pytest_pycollect_makemodule(module_path, parent):
    return skip_module_without("ros", module_path, parent)
