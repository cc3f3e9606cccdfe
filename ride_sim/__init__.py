"""ride_sim: vehicle ride-comfort co-simulation (quarter, half and full car with seated humans)."""

__version__ = "0.1.0"
