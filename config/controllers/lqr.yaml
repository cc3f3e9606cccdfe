# LQR full-state feedback on the suspension actuators, designed at the loop rate with the
# one-sample actuator delay built in (ride_controller.lqr): the commands in flight are part of
# the design state, and the body-acceleration weight's cross term with the force is kept.
# Reference controller, not from the seed. Weights [A], Bryson-like 1 / (acceptable value)^2,
# chosen so that on ISO 8608 class C at 20 m/s both quarter_car and half_car keep the RMS
# dynamic tyre load ratio near 0.3 (below 1/3) while the head Wk a_w about halves (quarter car)
# or drops by ~60 % (half car) against passive.
name: lqr
description: LQR on body heave and pitch acceleration, suspension travel and tyre deflection
type: lqr
weights:
  body_acceleration: 1.0          # (m/s^2)^-2: 1 m/s^2 body heave acceleration
  body_pitch_acceleration: 0.5    # (rad/s^2)^-2: models with a pitch DOF (an empty group elsewhere)
  suspension_travel: 1100.0       # m^-2: 1 / (30 mm)^2
  tyre_deflection: 7000.0         # m^-2: 1 / (12 mm)^2
force_weight: 1.0e-07             # N^-2: 1 / (3.2 kN)^2
