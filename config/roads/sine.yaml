# A continuous sinusoidal road (washboard-like long waves) from start_m on, flat before.
type: sine
speed_m_s: 20.0       # [A] 72 km/h
amplitude_m: 0.01     # [A] 10 mm amplitude
wavelength_m: 10.0    # [A] 10 m: 2 Hz at 20 m/s, just above typical body bounce (1-1.5 Hz)
start_m: 10.0         # [A] 0.5 s of flat road at 20 m/s first
side: both            # [A]
