# Half car (bounce, pitch, two axles) + seat + 4-DOF human of the seed (Table 2): 9 DOF.
# Override the seat position with --set parameters.seat_x_m=-0.5 (m, negative = behind the CG).
name: half_car
description: seed half car (Table 2) with seat and the seed's Wan & Schimmels-topology human
include: [parts/half_vehicle_seed.yaml, parts/human_abbas_seed.yaml]
