# Seat and suspension design of the seed quarter car (the seed's question: seat and suspension
# together) over its operating conditions. Design: a full grid of seat stiffness and damping and of
# the suspension damper, the seed's 475 N s/m (damping ratio 0.10 of the body mode) and ratios 0.2
# and 0.4 (the usual passenger-car range). Conditions: ISO 8608 classes C and D at 10, 20 and 30
# m/s, weighted, each on the same 4 road realisations. 3 x 3 x 3 designs x 6 conditions x 4
# realisations = 648 cases; passive car, 10 s at 1 kHz; the metrics skip the first 2 s (the
# default settle_s of an ISO 8608 road that starts at its random height: docs/SWEEPS.md).
name: seat_grid
description: seat stiffness and damping and suspension damping of the seed quarter car, classes C-D at 10-30 m/s
base:
  model: quarter_car
  road: iso8608_C
  road_seed: 1            # realisation r is road seed 1 + r (the same roads for every design)
  controller: passive
  duration_s: 10.0
  rate_hz: 1000.0
conditions:               # [A] a usage mix: mostly class C; a condition's weight is the product
  road: {C: 0.7, D: 0.3}
  speed_m_s: {10: 0.3, 20: 0.4, 30: 0.3}   # m/s: town, country road, motorway
  realisations: 4
aggregate: mean           # the weighted mean over the conditions
sampling: {method: grid}
axes:
  links.seat.stiffness_n_m: [20000, 40000, 80000]     # N/m
  links.seat.damping_n_s_m: {min: 300, max: 2400, count: 3, scale: log}   # N s/m
  links.suspension.damping_n_s_m: [475, 950, 1900]    # N s/m: body-mode damping ratio 0.10, 0.20, 0.40
limits:                   # what a vehicle engineer sets, not tuned to any design
  suspension_travel_peak_m: 0.08   # the model's stroke: its bump stop's compression clearance (80 mm)
  tyre_load_ratio_rms: 0.35        # road holding: r.m.s. dynamic / static tyre load (0.3-0.4, the usual criterion)
