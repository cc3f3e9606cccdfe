# Half car of the seed (Table 2): sprung body in bounce and pitch, front and rear axles, and the
# seat at a longitudinal position given by the parameter seat_x_m.
# Sign convention: x positive forward from the body CG; pitch positive nose-up; a point at x
# moves by z + x * pitch.
parameters:
  front_axle_x_m: 1.098       # [S] CG to front axle, a
  rear_axle_x_m: -1.468       # [S] CG to rear axle, -b
  seat_x_m: -0.20             # [A] seat 0.20 m behind the CG, toward the rear axle (not in the seed); worth sweeping
contacts:
  front: {x_m: "${front_axle_x_m}"}
  rear: {x_m: "${rear_axle_x_m}"}
bodies:
  body: {mass_kg: 505.1, pitch_inertia_kg_m2: 651.0, group: vehicle, label: vehicle body}  # [S]
  front_axle: {mass_kg: 28.58, group: wheel, label: front wheel}   # [S] m2
  rear_axle: {mass_kg: 54.32, group: wheel, label: rear wheel}     # [S] m1
  seat: {mass_kg: 35.0, group: seat}                                # [S] m3
links:
  front_tyre: {kind: tyre, lower: road.front, upper: front_axle, stiffness_n_m: 155900.0, damping_n_s_m: 0.0}  # [S] K2, C2
  rear_tyre: {kind: tyre, lower: road.rear, upper: rear_axle, stiffness_n_m: 155900.0, damping_n_s_m: 0.0}     # [S] K1, C1
  # Suspension values are not in the seed [A]: from ride frequencies 1.2 Hz front and 1.35 Hz
  # rear (flat-ride rule), tyre in series, damping ratio 0.25; static body load 289.0 kg front
  # and 216.1 kg rear (docs/MODELS.md, "Provenance").
  front_suspension:
    kind: suspension
    lower: front_axle
    upper: {body: body, x_m: "${front_axle_x_m}"}
    stiffness_n_m: 18000.0    # [A]
    damping_n_s_m: 1150.0     # [A]
    bump_stop: {compression_clearance_m: 0.08, rebound_clearance_m: 0.10, stiffness_n_m: 500000.0}  # [A]
  rear_suspension:
    kind: suspension
    lower: rear_axle
    upper: {body: body, x_m: "${rear_axle_x_m}"}
    stiffness_n_m: 17000.0    # [A]
    damping_n_s_m: 970.0      # [A]
    bump_stop: {compression_clearance_m: 0.08, rebound_clearance_m: 0.10, stiffness_n_m: 500000.0}  # [A]
  seat:
    kind: seat
    lower: {body: body, x_m: "${seat_x_m}"}
    upper: seat
    stiffness_n_m: 15000.0    # [S] K3
    damping_n_s_m: 150.0      # [S] C3
actuators:
  front: {lower: front_axle, upper: {body: body, x_m: "${front_axle_x_m}"}, force_limit_n: 3000.0, rate_limit_n_s: 300000.0}   # [A] as the quarter car
  rear: {lower: rear_axle, upper: {body: body, x_m: "${rear_axle_x_m}"}, force_limit_n: 3000.0, rate_limit_n_s: 300000.0}    # [A]
  seat: {lower: {body: body, x_m: "${seat_x_m}"}, upper: seat, force_limit_n: 1000.0, rate_limit_n_s: 100000.0}  # [A]
outputs:
  floor_at_seat: {point: {body: body, x_m: "${seat_x_m}"}}   # body floor under the seat
  body_front: {point: {body: body, x_m: "${front_axle_x_m}"}}              # body above the front axle
  body_rear: {point: {body: body, x_m: "${rear_axle_x_m}"}}              # body above the rear axle
