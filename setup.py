"""ament_python package ride_sim: also installable with pip (see the Makefile)."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "ride_sim"


def version() -> str:
    with open(os.path.join(PACKAGE, "__init__.py")) as f:
        for line in f:
            if line.startswith("__version__"):
                return line.split("=")[1].strip().strip('"')
    raise RuntimeError("no __version__")


def config_files():
    """config/ to share/ride_sim/config/, folder by folder."""
    entries = []
    for folder in sorted({os.path.dirname(p) for p in glob("config/**/*", recursive=True) if os.path.isfile(p)}):
        files = [p for p in glob(os.path.join(folder, "*")) if os.path.isfile(p)]
        entries.append((os.path.join("share", PACKAGE, folder), files))
    return entries


# The ROS node executables, as `ros2 run ride_sim <name>` finds them.
NODES = {
    "plant": "ride_sim.ros.plant_node:main",
    "road": "ride_road.node:main",
    "controller": "ride_controller.node:main",
    "recorder": "ride_sim.ros.recorder:main",
    "player": "ride_sim.ros.player:main",
}

setup(
    name=PACKAGE,
    version=version(),
    packages=find_packages(include=["ride_sim", "ride_sim.*", "ride_road", "ride_road.*",
                                    "ride_controller", "ride_controller.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        (os.path.join("share", PACKAGE), ["package.xml"]),
        # `ros2 launch ride_sim ride_sim.launch.py` finds it in the package's share folder
        (os.path.join("share", PACKAGE, "launch"), sorted(glob("launch/*.launch.py"))),
        # Launchers for a ros2-run style lookup after a plain `pip install .` (pip ignores
        # setup.cfg's script_dir); colcon installs the console scripts there itself.
        (os.path.join("lib", PACKAGE), sorted(glob("scripts/lib/*"))),
    ] + config_files(),
    # data files read at run time (the seed's tables)
    package_data={PACKAGE: ["data/*.yaml"]},
    # numpy etc. only: rclpy and the messages come from the ROS distro (or, off a distro, from
    # the PyPI wheels in requirements-ros.txt).
    # dask/distributed/pyarrow/bokeh: `ride-sim sweep` (tested with dask and distributed 2026.11.0,
    # pyarrow 26.0.1, bokeh 3.9.2; bokeh serves the Dask dashboard).
    install_requires=["numpy", "scipy", "matplotlib", "PyYAML", "rosbags>=0.11.9,<0.12", "mcap>=1.6,<2",
                      "dask>=2026.11.0,<2027", "distributed>=2026.11.0,<2027", "pyarrow>=26,<27",
                      "bokeh>=3.1,<4"],
    # `ride-sim sweep optimise | sobol | export` (docs/SWEEPS.md; imported only when those commands
    # run): tested with optuna 5.1.0, SALib 1.6.0, xarray 2026.9.0, pandas 3.1.2; netCDF through
    # scipy's netCDF-3 writer unless netCDF4 or h5netcdf is installed.
    extras_require={"studies": ["optuna>=5,<6", "SALib>=1.5,<2", "xarray>=2024.1", "pandas>=2"]},
    python_requires=">=3.10",
    zip_safe=True,
    maintainer="ride_sim developers",
    maintainer_email="dev@ride-sim.invalid",
    description="Vehicle ride-comfort co-simulation with ROS 2 nodes and rosbag2 recording",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": ["ride-sim = ride_sim.cli:main"] + [f"{k} = {v}" for k, v in NODES.items()],
    },
)
