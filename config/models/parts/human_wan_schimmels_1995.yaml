# Wan & Schimmels (1995) 4-DOF seated human, original values [L]: Y. Wan, J.M. Schimmels,
# ASME BED-Vol. 31 (1995) 333-334, as reproduced in W. Abbas et al., Engineering 2 (2010) 710-719.
# Four masses, five spring/damper pairs (the spine pair joins pelvis and upper torso).
bodies:
  pelvis: {mass_kg: 36.0, group: human}        # [L] (same as the seed's Table 2)
  lower_torso: {mass_kg: 5.5, group: human, label: lower torso (viscera)}  # [L]
  upper_torso: {mass_kg: 15.0, group: human, label: upper torso}  # [L]
  head: {mass_kg: 4.17, group: human}          # [L]
links:
  seat_pelvis: {kind: human, lower: seat, upper: pelvis, stiffness_n_m: 49340.0, damping_n_s_m: 2475.0}               # [L] buttock/seat
  pelvis_lower_torso: {kind: human, lower: pelvis, upper: lower_torso, stiffness_n_m: 20000.0, damping_n_s_m: 330.0}  # [L] pelvis-viscera
  lower_upper_torso: {kind: human, lower: lower_torso, upper: upper_torso, stiffness_n_m: 10000.0, damping_n_s_m: 200.0}  # [L] viscera-upper torso
  neck: {kind: human, lower: upper_torso, upper: head, stiffness_n_m: 134400.0, damping_n_s_m: 250.0}                 # [L] neck
  spine: {kind: human, lower: pelvis, upper: upper_torso, stiffness_n_m: 192000.0, damping_n_s_m: 909.1}              # [L] spine
