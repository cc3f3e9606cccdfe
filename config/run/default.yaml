# Run parameters shared by every node of a co-simulation (ROS 2 parameter file):
#   ros2 run ride_sim plant --ros-args --params-file config/run/default.yaml
#   ride-sim run --params-file config/run/default.yaml --bag out/bags/x
/**:
  ros__parameters:
    model: quarter_car          # shipped model name or path
    model_set: [""]             # KEY=VALUE model overrides, e.g. "parameters.seat_x_m=-0.4"
    road: seed_sine_bump        # shipped road name or path
    road_seed: -1               # -1: the road's own seed
    road_speed_m_s: 0.0         # 0: the road's own speed
    controller: passive         # passive, pid_seed, pid_tuned, skyhook, groundhook, lqr, or a path
    rate_hz: 1000.0             # loop rate
    duration_s: 5.0
    mode: lockstep              # lockstep | realtime
    actuator_delay_steps: 1     # the command answering measurement k acts in step k + 1
    tyre_lift_off: false
    bump_stops: false
    sensors: [""]               # empty: an accelerometer per body, gyros, travel sensors, + the controller's
    watchdog_timeout_s: 0.0     # fail-safe passive after this long without a command; 0: 5 periods
                                # in realtime, 5 s of wall time in lockstep
    road_ahead_samples: 200     # how far the road node publishes ahead of the plant
    clock_period_steps: 1       # /clock after every step; N: after every N steps and the last
                                # (fewer messages per step; must be <= road_ahead_samples)
    realtime_priority: 50       # realtime mode: SCHED_FIFO p of the plant's threads; controller p-1,
                                # recorder p-2, road p-3 (0: normal scheduling; needs root or CAP_SYS_NICE)
    executor: events            # events (rclpy EventsExecutor) | single
    run_id: ""
