# Controller gains written by `ride-sim tune optimise` (ride_controller.tuning); each model
# family's block records how its gains were found and what they achieve.
name: pid_tuned
description: PID gains tuned for ride comfort (Wk head a_w) under limits
models:
  # === quarter_car: written by `ride-sim tune optimise` ===
  # command: ride-sim tune optimise --model quarter_car --base pid_seed --road iso8608_C --realisations 4 --seed 0 --duration 10 --fade-in 20 --target head --max-travel-peak 0.08 --max-travel-rms 0.0266667 --max-tyre-load-rms 0.333333 --max-evaluations 400 --rate 1000 --actuator-delay 1
  # model quarter_car; road iso8608_C (fade-in 20 m), 4 realisation(s) x 10 s seeds 0..3, 1000 Hz, actuator delay 1
  # objective: Wk a_w of head.z.acc; structure (measurements, actuators) from pid_seed
  # achieved (batched LTI loop): a_w head.z.acc 0.1625 m/s^2 vs passive 0.4298 (-62.2 %)
  #   seat a_w 0.4069 (passive 0.5637); body a_w 0.5353 (passive 0.6947) m/s^2
  #   peak suspension travel: 0.05004 m (passive 0.09668; limit 0.08)
  #   RMS suspension travel: 0.01449 m (passive 0.02025; limit 0.02667)
  #   RMS dynamic tyre load ratio: 0.3333 (passive 0.2964; limit 0.3333)
  #   peak actuator force: 884.6 N (passive 0; limit 3000)
  #   peak actuator slew rate: 3.598e+04 N/s (passive 0; limit 3e+05)
  #   peak seat travel: 0.0005982 m (passive 0.005031; limit none)
  #   closed-loop spectral radius 0.999067
  # engine.simulate check: a_w 0.1625 m/s^2, limited samples 0
  # What these gains are (read off, not tuned): P = 16 029 N s/m on the body velocity with I = -1.0 and
  # D = 3.6 next to it is in effect a skyhook damper of 16.0 kN s/m, 3.38x the body's critical
  # damping 2 sqrt(15 000 x 375) = 4743 N s/m; the shipped skyhook has 2.5 kN s/m (0.53x).
  # Held out (ride_controller.tuning.held_out_check, added after these gains were written; 8 more
  # realisations, seeds 4..11, each on its own, 10 s, fade-in 20 m): the RMS dynamic tyre load ratio is
  # 0.2971..0.3462 against the limit 0.3333, NOT met (worst +3.8 %); on the tuning seeds 0..3 one at a
  # time it is 0.3002..0.3732 (the limit holds only for the four pooled). The other limits are met.
  quarter_car:
    type: pid
    anti_windup: conditional
    limit_rate: true
    loops:
      body:
        measure: "actuator.suspension.upper.vel"
        gains: {p: 16029.433747617182, i: -1.034352727430405, d: 3.6109435101857734}
        actuators: {suspension: 1.0}
        integral: backward_euler
        derivative_filter_s: 0.01
        derivative_on: measurement
  # === half_car: written by `ride-sim tune optimise` ===
  # command: ride-sim tune optimise --model half_car --base pid_seed --road iso8608_C --realisations 4 --seed 0 --duration 10 --fade-in 20 --target head --max-travel-peak 0.08 --max-travel-rms 0.0266667 --max-tyre-load-rms 0.333333 --max-evaluations 600 --rate 1000 --actuator-delay 1
  # model half_car; road iso8608_C (fade-in 20 m), 4 realisation(s) x 10 s seeds 0..3, 1000 Hz, actuator delay 1
  # objective: Wk a_w of head.z.acc; structure (measurements, actuators) from pid_seed
  # achieved (batched LTI loop): a_w head.z.acc 0.1177 m/s^2 vs passive 0.6131 (-80.8 %)
  #   seat a_w 0.1041 (passive 0.5504); body a_w 0.6022 (passive 0.7592) m/s^2
  #   peak suspension travel: 0.04523 m (passive 0.04504; limit 0.08)
  #   RMS suspension travel: 0.01373 m (passive 0.01328; limit 0.02667)
  #   RMS dynamic tyre load ratio: 0.3333 (passive 0.2553; limit 0.3333)
  #   peak actuator force: 1943 N (passive 0; limit 3000)
  #   peak actuator slew rate: 1.088e+05 N/s (passive 0; limit 3e+05)
  #   peak seat travel: 0.003398 m (passive 0.01985; limit none)
  #   closed-loop spectral radius 0.999396
  # engine.simulate check: a_w 0.1177 m/s^2, limited samples 0
  # Held out (held_out_check, added later; seeds 4..11, each on its own): RMS dynamic tyre load ratio
  # 0.3052..0.3806 against 0.3333, NOT met (worst +14.2 %); the other limits are met.
  half_car:
    type: pid
    anti_windup: conditional
    limit_rate: true
    loops:
      front:
        measure: "actuator.front.upper.vel"
        gains: {p: 28921.956105092, i: 54.32652679939168, d: -0.7671952880971721}
        actuators: {front: 1.0}
        integral: backward_euler
        derivative_filter_s: 0.01
        derivative_on: measurement
      rear:
        measure: "actuator.rear.upper.vel"
        gains: {p: 8590.013422931608, i: 49.81907468954326, d: 2.6924326833837746}
        actuators: {rear: 1.0}
        integral: backward_euler
        derivative_filter_s: 0.01
        derivative_on: measurement
