# Nonlinear study: tyre lift-off and bump stops on a rough class E road (per-step engine),
# suspension stiffness and damping by a scrambled Sobol sequence (32 designs), one realisation.
name: liftoff_sobol
description: suspension stiffness and damping on class E with tyre lift-off and bump stops
base:
  model: quarter_car
  road: iso8608_E
  controller: passive
  duration_s: 5.0
  rate_hz: 1000.0
  tyre_lift_off: true
  bump_stops: true
conditions:
  road: [E]
  realisations: 1          # one road: no confidence interval (give 2 or more for one)
sampling: {method: sobol, samples: 32, seed: 3}
axes:
  links.suspension.stiffness_n_m: {min: 8000, max: 40000}            # N/m
  links.suspension.damping_n_s_m: {min: 300, max: 3000, scale: log}  # N s/m
