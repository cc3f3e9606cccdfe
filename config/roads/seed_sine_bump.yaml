# The seed paper's isolated road irregularity (models.md section 4):
#   s = A sin(pi V t / l) for 0 <= t <= l / V, zero elsewhere; forcing frequency omega = pi V / l.
# The seed states omega = 62.83 rad/s ("10 Hz") [S]; its amplitude and speed are unreadable
# ("78.95m"), so both are assumptions here. The road is geometric (a bump of length l), so the
# forcing frequency is pi V / l: a --speed override changes it.
type: half_sine_bump
speed_m_s: 20.0     # [A] 72 km/h, a common ride-comfort test speed; the seed's value is unreadable
length_m: 1.0       # [derived] l = pi V / omega = pi * 20 / 62.83 = 1.000 m, from omega [S] and V [A]
amplitude_m: 0.05   # [A] 50 mm: a pronounced but drivable irregularity (the seed's value is unreadable)
start_m: 10.0       # [A] 0.5 s of flat road at 20 m/s before the bump, so plant states settle visibly
side: both          # [S] the seed's quarter and half car have no lateral dimension
