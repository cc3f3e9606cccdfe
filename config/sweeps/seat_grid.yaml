# Seat design on an ISO 8608 class C road: full grid of seat stiffness and damping, passive car.
# 3 x 3 designs x 4 road realisations = 36 cases; quarter car, 10 s at 1 kHz.
name: seat_grid
description: seat stiffness and damping of the seed quarter car on class C at 20 m/s
base:
  model: quarter_car
  road: iso8608_C
  road_seed: 1            # realisation r is road seed 1 + r (the same roads for every design)
  controller: passive
  duration_s: 10.0
  rate_hz: 1000.0
realisations: 4
sampling: {method: grid}
axes:
  links.seat.stiffness_n_m: [20000, 40000, 80000]     # N/m
  links.seat.damping_n_s_m: {min: 300, max: 2400, count: 3, scale: log}   # N s/m
limits:
  suspension_travel_peak_m: 0.08
  tyre_load_ratio_peak: 1.0
