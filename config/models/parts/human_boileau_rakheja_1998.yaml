# Boileau & Rakheja (1998), Int. J. Ind. Ergonomics 22:449-472 [L]: 4 masses in a chain, fitted
# to averaged seat-to-head transmissibility and driving-point impedance (driving posture).
bodies:
  pelvis: {mass_kg: 12.78, group: human, label: thighs and pelvis}   # [L]
  lower_torso: {mass_kg: 8.62, group: human, label: lower torso}     # [L]
  upper_torso: {mass_kg: 28.49, group: human, label: chest and upper torso}  # [L]
  head: {mass_kg: 5.31, group: human, label: head and neck}          # [L]
links:
  seat_pelvis: {kind: human, lower: seat, upper: pelvis, stiffness_n_m: 90000.0, damping_n_s_m: 2064.0}                 # [L]
  pelvis_lower_torso: {kind: human, lower: pelvis, upper: lower_torso, stiffness_n_m: 162800.0, damping_n_s_m: 4585.0}  # [L]
  lower_upper_torso: {kind: human, lower: lower_torso, upper: upper_torso, stiffness_n_m: 183000.0, damping_n_s_m: 4750.0}  # [L]
  neck: {kind: human, lower: upper_torso, upper: head, stiffness_n_m: 310000.0, damping_n_s_m: 400.0}                   # [L]
