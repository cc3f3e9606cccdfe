# Plain 2-DOF quarter car (seed Table 1 wheel and body), no seat and no human.
name: quarter_car_2dof
description: 2-DOF quarter car of the seed (Table 1), no seat or human
contacts:
  wheel: {x_m: 0.0}   # [A] the reference point: one tyre contact
bodies:
  wheel: {mass_kg: 60.0, group: wheel}                          # [S] m1
  body: {mass_kg: 375.0, group: vehicle, label: vehicle body}   # [S] m2
links:
  tyre: {kind: tyre, lower: road.wheel, upper: wheel, stiffness_n_m: 200000.0, damping_n_s_m: 7.0}   # [S] K1, C1
  suspension:
    kind: suspension
    lower: wheel
    upper: body
    stiffness_n_m: 15000.0    # [S] K2
    damping_n_s_m: 475.0      # [S] C2
    bump_stop: {compression_clearance_m: 0.08, rebound_clearance_m: 0.10, stiffness_n_m: 500000.0}  # [A]
actuators:
  suspension: {lower: wheel, upper: body, force_limit_n: 3000.0, rate_limit_n_s: 300000.0}  # [A]
