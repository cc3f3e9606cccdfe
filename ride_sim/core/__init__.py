"""The simulation core: models, the plant, the offline engine, run configuration and parameters.

Plain Python and numpy/scipy; nothing here imports ROS 2, a road or a controller package
(docs/ARCHITECTURE.md).
"""
