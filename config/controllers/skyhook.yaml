# Skyhook damping (Karnopp): F = -c_sky * v_body on every suspension actuator, v_body the
# absolute vertical velocity of the body point the actuator pushes on. In parallel with the
# passive damper. Reference controller, not from the seed.
name: skyhook
description: skyhook damping on the suspension actuators
type: skyhook
# [A] 2500 N s/m: 0.53x the critical damping of the quarter-car body on its suspension,
# 2 sqrt(k m) = 2 sqrt(15 000 N/m x 375 kg) = 4743 N s/m (seed Table 1: K2, m2)
damping_n_s_m: 2500.0
