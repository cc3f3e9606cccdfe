# Seated human of the seed's quarter car (Table 1), attributed by the seed to Papalukopoulos &
# Natsiavas, J. Sound Vib. 304 (2007) 50-71 [L] (their table not re-read). Values as printed [S].
# Topology: seat - pelvis - torso, viscera and head each hanging on the torso (the consistent
# reading of the seed's equations 1-7; its eq. 5 repeats K5 and mixes K4/K5).
# Warning: on a rigid seat this set gives a seat-to-head transmissibility peak of about 2.5 near
# 3.4 Hz, outside typical measured responses; the torso-pelvis link (6.8e6 N/m) is effectively rigid.
bodies:
  pelvis: {mass_kg: 29.0, group: human}    # [S] m4
  torso: {mass_kg: 21.8, group: human}     # [S] m5
  viscera: {mass_kg: 6.8, group: human}    # [S] m6
  head: {mass_kg: 5.5, group: human}       # [S] m7
links:
  seat_pelvis: {kind: human, lower: seat, upper: pelvis, stiffness_n_m: 33000.0, damping_n_s_m: 488.0}     # [S] K4, C4
  pelvis_torso: {kind: human, lower: pelvis, upper: torso, stiffness_n_m: 6800000.0, damping_n_s_m: 2674.0} # [S] K5, C5
  torso_viscera: {kind: human, lower: torso, upper: viscera, stiffness_n_m: 2900.0, damping_n_s_m: 165.0}  # [S] K6, C6
  torso_head: {kind: human, lower: torso, upper: head, stiffness_n_m: 202200.0, damping_n_s_m: 210.0}      # [S] K7, C7
