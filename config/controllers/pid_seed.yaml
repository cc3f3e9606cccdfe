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
# What the seed gains do (ride-sim, this reading): with P ~ 100 N s/m against the 475 N s/m
# passive damper (quarter car) the loop is very weak; see the report printed by
# `ride-sim tune passive` / the ride_controller tests for the figures.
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
