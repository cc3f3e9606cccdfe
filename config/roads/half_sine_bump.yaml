# A half-sine speed hump: z = A sin(pi (d - d0) / l) on [d0, d0 + l], zero elsewhere.
type: half_sine_bump
speed_m_s: 8.33     # [A] 30 km/h, the speed a residential hump is designed for
amplitude_m: 0.075  # [A] 75 mm, a typical round-top road hump height
length_m: 3.7       # [A] 3.7 m, a typical round-top road hump length (omega = pi V / l = 7.1 rad/s)
start_m: 4.17       # [A] 0.5 s of flat road at 8.33 m/s before the hump
side: both          # [A]
