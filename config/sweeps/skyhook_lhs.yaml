# Skyhook damping and suspension damping by Latin hypercube (64 designs), class C, 20 m/s.
name: skyhook_lhs
description: skyhook gain against passive suspension damping, Latin hypercube
base:
  model: quarter_car
  road: iso8608_C
  controller: skyhook
  duration_s: 10.0
  rate_hz: 1000.0
sampling: {method: lhs, samples: 64, seed: 7}
axes:
  controller.damping_n_s_m: {min: 200, max: 5000, scale: log}        # N s/m, skyhook gain
  links.suspension.damping_n_s_m: {min: 200, max: 3000, scale: log}  # N s/m, passive damper
limits:
  suspension_travel_peak_m: 0.08
  actuator_force_peak_n: 3000
