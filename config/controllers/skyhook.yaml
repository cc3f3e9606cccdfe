# Skyhook damping (Karnopp): F = -c_sky * v_body on every suspension actuator, v_body the
# absolute vertical velocity of the body point the actuator pushes on. In parallel with the
# passive damper. Reference controller, not from the seed.
name: skyhook
description: skyhook damping on the suspension actuators
type: skyhook
damping_n_s_m: 2500.0     # [A] about 1.5x critical for the 375 kg quarter-car body on 15 kN/m
