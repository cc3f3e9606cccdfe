# The seed paper's PID controllers (section IV.B), with the gains exactly as printed [S].
#
# What the seed says [S]: "The output is fed back to the input to form a closed loop system";
# e(t) = Y(t) - R(t); U = Kp e + Ki int(e) + Kd de/dt; quarter car P = 94.205, I = 15.741,
# D = 51.358 ("Ziegler-Nichols and direct tuning"); half car "two of the outputs are fed back",
# P = 152.32, I = 68.921, D = 19.826 for both loops.
#
# What the seed does NOT say, and the reading chosen here [A]:
# - which output is measured: the vehicle body's vertical velocity (m/s), at the body point
#   above each actuator. Velocity feedback is the reading under which a P gain is a damping
#   coefficient (skyhook); with displacement the P term would be a 94 N/m spring next to the
#   15 000 N/m suspension spring, even weaker.
# - where the force acts: the suspension actuator between wheel and body (the seat actuator is
#   the alternative location, not used here).
# - units: N per SI unit of the measured output: P in N/(m/s) = N s/m, I in N/m, D in N s^2/m
#   (= kg: the D term on velocity acts like an added body mass of D kg).
# - sign: ride_sim uses e = R - Y (negative feedback) with forces positive pushing the body up.
#   Printed e = Y - R with the same gains only flips the sign of every gain; taken literally
#   it would be positive feedback. The Simulink loop of the seed's Fig. 4 is the usual negative
#   feedback, so the gains are used with e = R - Y. R = 0: regulate to static equilibrium.
# - the derivative filter: 10 ms, the Simulink PID block's default N = 100 rad/s [A]; the
#   integral is backward Euler; anti-windup by conditional integration.
# - half car: "two of the outputs" read as one loop per axle: front body velocity -> front
#   actuator, rear body velocity -> rear actuator.
#
# What the seed gains do (this reading, 1 kHz, one-sample delay, engine.simulate) [measured]:
# they are very weak. P = 94 N s/m adds a fifth to the 475 N s/m passive damper (quarter car)
# and P = 152 N s/m is a seventh of the 1150 / 970 N s/m half-car dampers; the I term (16 or
# 69 N/m) is a spring next to 15-18 kN/m, the D term (51 or 20 kg) a small added mass. Peak
# forces stay near 100-250 N of the 3 kN available.
#   quarter_car, seed_sine_bump: peak body acc 5.06 -> 4.61 m/s^2, head 1.84 -> 1.67 (-9 %)
#   quarter_car, iso8608_C (seed 1, 10 s): head Wk a_w 0.451 -> 0.393 m/s^2 (-13 %)
#   half_car, seed_sine_bump: peak body acc 6.76 -> 6.65, head 1.31 -> 1.18 m/s^2 (-10 %)
#   half_car, iso8608_C: head Wk a_w 0.670 -> 0.590 m/s^2 (-12 %)
# Nothing like the seed's Tables 4-6 (head peak 111.5 -> 9.45 m/s^2, -92 %). Read as a
# displacement feedback instead, the same gains change almost nothing (< 1 %). The same loop's
# Ziegler-Nichols ultimate gain is Ku = 3.8e5 N s/m, Tu = 6 ms (set by the sample delay, the
# body acting as a free 375 kg mass: Ku ~ m / dt), so these gains are not ZN gains of this
# loop either. pid_tuned.yaml has gains tuned by ride_controller.tuning for comparison.
name: pid_seed
description: seed PID gains as printed (section IV.B), body velocity feedback to the suspension actuator(s)
models:
  quarter_car:
    type: pid
    anti_windup: conditional
    integral: backward_euler
    derivative_filter_s: 0.01   # [A] Simulink default N = 100 rad/s
    derivative_on: measurement
    loops:
      body:
        measure: actuator.suspension.upper.vel   # [A] body vertical velocity (= body.z.vel)
        gains: {p: 94.205, i: 15.741, d: 51.358}  # [S] seed section IV.B
        actuators: suspension                     # [A] suspension actuator
  half_car:
    type: pid
    anti_windup: conditional
    integral: backward_euler
    derivative_filter_s: 0.01   # [A]
    derivative_on: measurement
    loops:
      front:
        measure: actuator.front.upper.vel        # [A] body velocity above the front axle
        gains: {p: 152.32, i: 68.921, d: 19.826}  # [S]
        actuators: front
      rear:
        measure: actuator.rear.upper.vel         # [A] body velocity above the rear axle
        gains: {p: 152.32, i: 68.921, d: 19.826}  # [S]
        actuators: rear
