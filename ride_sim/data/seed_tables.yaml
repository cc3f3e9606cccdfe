# The seed's Tables 4-6, copied verbatim as data from its section VI (Conclusions), "Percentage
# reduction in acceleration responses using PID controller", and its PID gains (section IV.B).
# Units as printed: m/s^2; the unit of the half car's "Pitch" row is not stated (compared with our
# pitch acceleration, rad/s^2). Read by ride_sim/analysis/seed.py.
source: M.V.V.K. Sandhya Nagamani, S. Srinivasa Rao, S. Adinarayana, "Minimization of Human Body Responses
  Due to Automobile Vibrations in Quarter Car and Half Car Models Using PID Controller", Tables 4, 5 and
  6 (cited in CITATION.cff)
columns: [component as printed, our segment, without PID, with PID, '% Decrease as printed']
tables:
  table_4:
    title: Quarter Car, Sinusoidal input
    rows:
    - [Wheel, wheel.z, 500.0, 9.6, 98.08]
    - [Vehicle Body, body.z, 30.6, 9.464, 69.07]
    - [Seat, seat.z, 112.3, 9.5, 91.5]
    - [Pelvis, pelvis.z, 50.38, 9.45, 81.24]
    - [Torso, torso.z, 120.6, 9.45, 92.16]
    - [Viscera, viscera.z, 25.0, 9.45, 62.2]
    - [Head, head.z, 111.5, 9.44, 91.8]
  table_5:
    title: Quarter Car, Random input
    rows:
    - [Wheel, wheel.z, 0.0223, 0.000685, 3.06]
    - [Vehicle Body, body.z, 0.00685, 0.000685, 11.0]
    - [Seat, seat.z, 0.004, 0.0005, 14.28]
    - [Pelvis, pelvis.z, 0.0028, 0.000685, 32.3]
    - [Torso, torso.z, 0.0025, 0.0005, 25.0]
    - [Viscera, viscera.z, 0.00268, 0.000685, 34.3]
    - [Head, head.z, 0.0025, 0.00068, 37.3]
  table_6:
    title: Half Car, Sinusoidal input
    rows:
    - [Rear Wheel, rear_axle.z, 70.88, 0.5, 99.29]
    - [Front wheel, front_axle.z, 72.5, 0.5, 99.31]
    - [Vehicle Body, body.z, 12.5, 0.73, 94.16]
    - [Pitch, body.pitch, 2.715, 0.7, 74.21]
    - [Seat, seat.z, 1.724, 0.773, 55.16]
    - [Pelvis, pelvis.z, 1.65, 0.771, 53.27]
    - [Lower Torso, lower_torso.z, 1.62, 0.77, 52.46]
    - [Upper Torso, upper_torso.z, 1.125, 0.73, 35.1]
    - [Head, head.z, 1.014, 0.77, 24.0]
pid_gains:
  section: IV.B
  order: [P, I, D]
  models:
    quarter_car: [94.205, 15.741, 51.358]
    half_car: [152.32, 68.921, 19.826]
