# The seed's half-car human (Table 2): the Wan & Schimmels topology with the seed's printed
# values, most likely the genetic-algorithm re-fit of W. Abbas et al. (2010, 2013) [L].
# The seed prints four of the five spring/damper pairs. Reading [A]: its four pairs map onto
# seat-pelvis, pelvis-lower torso, lower torso-upper torso, upper torso-head in that order, and
# the missing spine pair is taken from the Wan & Schimmels original (192 000 N/m, 909.1 Ns/m).
bodies:
  pelvis: {mass_kg: 36.0, group: human}        # [S] m4
  lower_torso: {mass_kg: 5.5, group: human, label: lower torso}   # [S] m5
  upper_torso: {mass_kg: 15.0, group: human, label: upper torso}  # [S] m6
  head: {mass_kg: 4.17, group: human}          # [S] m7
links:
  seat_pelvis: {kind: human, lower: seat, upper: pelvis, stiffness_n_m: 49340.0, damping_n_s_m: 2475.0}                  # [S] K4, C4
  pelvis_lower_torso: {kind: human, lower: pelvis, upper: lower_torso, stiffness_n_m: 164000.0, damping_n_s_m: 1239.1}   # [S] K5, C5
  lower_upper_torso: {kind: human, lower: lower_torso, upper: upper_torso, stiffness_n_m: 100000.0, damping_n_s_m: 200.0} # [S] K6, C6
  neck: {kind: human, lower: upper_torso, upper: head, stiffness_n_m: 166900.0, damping_n_s_m: 310.0}                    # [S] K7, C7
  spine: {kind: human, lower: pelvis, upper: upper_torso, stiffness_n_m: 192000.0, damping_n_s_m: 909.1}                 # [A] from [L] Wan & Schimmels
