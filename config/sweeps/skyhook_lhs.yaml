# Skyhook damping and suspension damping by Latin hypercube (64 designs), class C at 20 m/s,
# 2 road realisations each (the same for every design): 128 cases.
name: skyhook_lhs
description: skyhook gain against passive suspension damping, Latin hypercube
base:
  model: quarter_car
  road: iso8608_C
  controller: skyhook
  duration_s: 10.0
  rate_hz: 1000.0
conditions:
  road: [C]
  speed_m_s: [20]          # m/s
  realisations: 2
sampling: {method: lhs, samples: 64, seed: 7}
axes:
  controller.damping_n_s_m: {min: 200, max: 5000, scale: log}        # N s/m, skyhook gain
  links.suspension.damping_n_s_m: {min: 200, max: 3000, scale: log}  # N s/m, passive damper
limits:
  suspension_travel_peak_m: 0.08   # the model's stroke: its bump stop's compression clearance (80 mm)
  actuator_force_peak_n: 3000      # the actuator's force limit
