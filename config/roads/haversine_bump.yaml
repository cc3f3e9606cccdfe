# A haversine (1 - cos) bump: z = A (1 - cos(2 pi (d - d0) / l)) / 2 on [d0, d0 + l]; unlike
# the half sine its slope is continuous, so the tyre sees no velocity step.
type: haversine_bump
speed_m_s: 20.0     # [A] 72 km/h, as the seed bump
amplitude_m: 0.05   # [A] 50 mm, as the seed bump, for comparison of the two shapes
length_m: 2.0       # [A] 2 m: 0.1 s at 20 m/s, i.e. a (1 - cos) pulse at 10 Hz, the seed's forcing frequency
start_m: 10.0       # [A] 0.5 s of flat road at 20 m/s first
side: both          # [A]
