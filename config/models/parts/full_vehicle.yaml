# 7-DOF full car (bounce, pitch, roll, four wheels) with a driver's seat, built from the seed's
# half car [S] mirrored to both sides where a value exists, and assumptions [A] where it does not.
# x positive forward, y positive left, pitch nose-up, roll left side up: z + x*pitch + y*roll.
parameters:
  front_axle_x_m: 1.098       # [S] a, as the half car
  rear_axle_x_m: -1.468       # [S] -b
  left_y_m: 0.75              # [A] half of a 1.50 m track (the seed has no track)
  right_y_m: -0.75            # [A]
  seat_x_m: -0.20             # [A] as the half car
  seat_y_m: 0.37              # [A] driver on the left, half of a typical 0.74 m seat spacing
contacts:
  front_left: {x_m: "${front_axle_x_m}", y_m: "${left_y_m}"}
  front_right: {x_m: "${front_axle_x_m}", y_m: "${right_y_m}"}
  rear_left: {x_m: "${rear_axle_x_m}", y_m: "${left_y_m}"}
  rear_right: {x_m: "${rear_axle_x_m}", y_m: "${right_y_m}"}
bodies:
  body:
    mass_kg: 1010.2            # [A] twice the seed's half-car sprung mass
    pitch_inertia_kg_m2: 1302.0  # [A] twice the seed's half-car pitch inertia
    roll_inertia_kg_m2: 450.0    # [A] typical compact car (m (track/2)^2 x ~0.8)
    group: vehicle
    label: vehicle body
  front_left_wheel: {mass_kg: 28.58, group: wheel, label: front left wheel}   # [S] per axle end
  front_right_wheel: {mass_kg: 28.58, group: wheel, label: front right wheel}   # [S]
  rear_left_wheel: {mass_kg: 54.32, group: wheel, label: rear left wheel}   # [S]
  rear_right_wheel: {mass_kg: 54.32, group: wheel, label: rear right wheel}   # [S]
  seat: {mass_kg: 35.0, group: seat}                                            # [S]
links:
  front_left_tyre: {kind: tyre, lower: road.front_left, upper: front_left_wheel, stiffness_n_m: 155900.0, damping_n_s_m: 0.0}   # [S]
  front_right_tyre: {kind: tyre, lower: road.front_right, upper: front_right_wheel, stiffness_n_m: 155900.0, damping_n_s_m: 0.0}   # [S]
  rear_left_tyre: {kind: tyre, lower: road.rear_left, upper: rear_left_wheel, stiffness_n_m: 155900.0, damping_n_s_m: 0.0}   # [S]
  rear_right_tyre: {kind: tyre, lower: road.rear_right, upper: rear_right_wheel, stiffness_n_m: 155900.0, damping_n_s_m: 0.0}   # [S]
  front_left_suspension: {kind: suspension, lower: front_left_wheel, upper: {body: body, x_m: "${front_axle_x_m}", y_m: "${left_y_m}"}, stiffness_n_m: 18000.0, damping_n_s_m: 1150.0}   # [A] as the half car
  front_right_suspension: {kind: suspension, lower: front_right_wheel, upper: {body: body, x_m: "${front_axle_x_m}", y_m: "${right_y_m}"}, stiffness_n_m: 18000.0, damping_n_s_m: 1150.0}   # [A] as the half car
  rear_left_suspension: {kind: suspension, lower: rear_left_wheel, upper: {body: body, x_m: "${rear_axle_x_m}", y_m: "${left_y_m}"}, stiffness_n_m: 17000.0, damping_n_s_m: 970.0}   # [A] as the half car
  rear_right_suspension: {kind: suspension, lower: rear_right_wheel, upper: {body: body, x_m: "${rear_axle_x_m}", y_m: "${right_y_m}"}, stiffness_n_m: 17000.0, damping_n_s_m: 970.0}   # [A] as the half car
  seat: {kind: seat, lower: {body: body, x_m: "${seat_x_m}", y_m: "${seat_y_m}"}, upper: seat, stiffness_n_m: 15000.0, damping_n_s_m: 150.0}   # [S]
actuators:
  front_left: {lower: front_left_wheel, upper: {body: body, x_m: "${front_axle_x_m}", y_m: "${left_y_m}"}, force_limit_n: 3000.0}    # [A]
  front_right: {lower: front_right_wheel, upper: {body: body, x_m: "${front_axle_x_m}", y_m: "${right_y_m}"}, force_limit_n: 3000.0}   # [A]
  rear_left: {lower: rear_left_wheel, upper: {body: body, x_m: "${rear_axle_x_m}", y_m: "${left_y_m}"}, force_limit_n: 3000.0}   # [A]
  rear_right: {lower: rear_right_wheel, upper: {body: body, x_m: "${rear_axle_x_m}", y_m: "${right_y_m}"}, force_limit_n: 3000.0}   # [A]
outputs:
  floor_at_seat: {point: {body: body, x_m: "${seat_x_m}", y_m: "${seat_y_m}"}}
