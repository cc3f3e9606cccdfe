# Logarithmic sine sweep (chirp) for frequency-response runs: the lead contact's frequency sweeps
# 0.5 -> 30 Hz over 40 s at the nominal speed, covering body bounce/pitch (1-2 Hz), human
# resonances (4-8 Hz) and wheel hop (about 10 Hz). Constant velocity amplitude: the displacement
# is v / (2 pi f) (15.9 mm at 0.5 Hz, 0.27 mm at 30 Hz), the way an ISO w = 2 road excites
# (flat velocity spectrum), instead of a constant displacement that would be violent at 30 Hz.
type: sine_sweep
speed_m_s: 20.0                # [A] 72 km/h
start_frequency_hz: 0.5        # [A] below the body modes
end_frequency_hz: 30.0         # [A] above wheel hop
duration_s: 40.0               # [A] about 6.8 s per octave: quasi-steady through the lightly damped modes
sweep: logarithmic             # [A] equal time per octave
velocity_amplitude_m_s: 0.05   # [A] 0.05 m/s, a moderate road input velocity
taper_s: 1.0                   # [A] 1 s half-cosine fade in and out: no velocity step at the ends
start_m: 10.0                  # [A] 0.5 s of flat road at 20 m/s first
side: both                     # [A]
