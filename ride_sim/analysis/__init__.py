"""Ride-comfort analysis: ISO 2631-1 frequency weightings and metrics (no ROS dependency).

``iso2631`` holds the weightings (analog definition, SOS and FFT implementations).
"""

from .iso2631 import (
    METHODS,
    SOS_TOLERANCE,
    SOS_TOLERANCE_ABOVE,
    WEIGHTINGS,
    Weighting,
    analog_response,
    auto_method,
    default_fft_pad_s,
    discrete_response,
    sos_coefficients,
    sos_error,
    sos_error_above_range,
    weight,
)

__all__ = [
    "METHODS", "SOS_TOLERANCE", "SOS_TOLERANCE_ABOVE", "WEIGHTINGS", "Weighting",
    "analog_response", "auto_method", "default_fft_pad_s", "discrete_response",
    "sos_coefficients", "sos_error", "sos_error_above_range", "weight",
]
