# Every parameter of every ride_sim node, with its default (generated from ride_sim/core/parameters.py;
# test/ride_sim/core/test_parameters.py checks that this file is what it generates). One file for the whole run:
#   ros2 run ride_sim plant --ros-args --params-file config/run/default.yaml   (and road, controller,
#   recorder, player), or ride-sim run --params-file config/run/default.yaml --bag out/bags/x
# '/**' holds the run parameters, which every node reads (read-only); each node's own follow in
# the section named after it.

/**:
  ros__parameters:
    model: quarter_car        # shipped model name (config/models) or path to a model YAML
    model_set: ['']           # KEY=VALUE model overrides by dotted key, e.g. 'parameters.seat_x_m=-0.4' ([''] for none)
    road: seed_sine_bump      # shipped road name (config/roads) or path to a road YAML
    road_seed: -1             # random-road seed; -1: the road file's own seed
    road_speed_m_s: 0.0       # vehicle speed over the road (m/s); 0: the road file's own speed
    controller: passive       # passive, pid_seed, pid_tuned, skyhook, groundhook, lqr, a controller YAML path, or external (no ride_sim controller: one of your own publishes the commands)
    rate_hz: 1000.0           # loop rate (Hz): one plant step, one measurement and one command per period
    duration_s: 5.0           # simulated time of the run (s)
    mode: lockstep            # lockstep (deterministic, as fast as the loop answers) or realtime (wall-clock rate)
    actuator_delay_steps: 1   # the command answering measurement k acts in step k + this (>= 0; 0 only if the controller's sensors do not depend on the force at once)
    tyre_lift_off: false      # tyres may leave the road (unilateral contact); false: linear tyre
    bump_stops: false         # suspension bump stops (stiff end stops beyond the free travel)
    sensors: ['']             # plant outputs published on /ride_sim/sensors besides the default set (ride-sim model info M --sensors) and what the controller reads, e.g. ['body.z.vel'] ([''] for none)
    sensor_models: ['']       # sensor models, 'SENSOR=PRESET' (mems_accelerometer, lvdt) or 'SENSOR={noise_density: 2e-4, bias: 0.01, quantisation: 0, lowpass_hz: 250, sample_rate_hz: 1000}' (SI units); [''] : ideal sensors
    sensor_seed: 0            # seed of the sensor models' noise (each sensor draws from its own stream)
    watchdog_timeout_s: 0.0   # fail-safe passive (zero actuator force) after this long without a command (s); 0: 5 periods in realtime, 5 s of wall time in lockstep
    road_ahead_samples: 200   # how many samples the road node publishes ahead of the plant
    road_block_samples: 50    # road samples per /ride_sim/road message (<= road_ahead_samples)
    state_block_samples: 50   # steps per /ride_sim/state and /ride_sim/outputs message (blocks; fewer messages per step; the last block may be shorter)
    clock_period_steps: 10    # /clock after every this many steps, and after the last (clock_period_steps + road_block_samples - 1 <= road_ahead_samples)
    overrun_policy: catch_up  # realtime: what the plant does with ticks whose deadline passed while it was late: skip (take one step now, drop the missed ticks' deadlines and count them; sim time falls behind wall time, and the summary says by how much) or catch_up (take every missed step at once, sim time stays on wall time)
    realtime_priority: 50     # realtime mode: SCHED_FIFO priority of the plant's threads; controller -1, recorder -2, road -3 (0: normal scheduling; needs root or CAP_SYS_NICE)
    executor: events          # rclpy executor of the nodes: events (EventsExecutor) or single (SingleThreadedExecutor)
    run_id: ''                # a name for the run, recorded in the bag ('' : none)

plant:
  ros__parameters:
    expect_recorder: true     # wait until a recorder subscribes to every topic before the first step, and until it holds everything before exiting
    expect_controller: true   # wait for a publisher on the commands topic before the first step (only when the run has a controller)
    startup_timeout_s: 120.0  # give up (exit 2, naming what is missing) if the peers do not connect within this (s); also how long the first command may take
    progress_period_s: 1.0    # print {"progress": fraction} to stderr this often (s; 0: never)
    command_node: ''          # name of the node whose commands are taken, e.g. /my_controller (a relative name is in the plant's namespace; '': controller, the run's, for a ride_sim controller; for an external one, the first publisher whose command is valid)
    road_node: road           # name of the node whose road samples are taken (a relative name, as the default, is in the plant's namespace; '': the first publisher whose sample fits; any other publisher is rejected, so a road publisher already in the domain cannot become the run's road)

road:
  ros__parameters:
    expect_recorder: true     # wait for a recorder before publishing, and until it holds every road sample before exiting
    startup_timeout_s: 120.0  # give up if the plant (and recorder) do not subscribe to the road, or the plant's /clock does not reach this node, within this (s)

controller:
  ros__parameters:
    expect_recorder: true     # before exiting, wait until a recorder holds every command sent
    startup_timeout_s: 120.0  # give up if the plant (and recorder) do not subscribe to the commands within this (s)
    plant_node: plant         # name of the node whose measurements are answered (the run's plant; a relative name, as the default, is in the controller's namespace; '': the first publisher whose measurement is valid)

recorder:
  ros__parameters:
    bag: ''                 # bag folder to create; '': a new folder ride_sim_YYYY_MM_DD-HH_MM_SS in the working directory (as ros2 bag record; an existing folder is never replaced unless overwrite)
    topics: ['']            # what to record: topic names (the type from ride_sim's topic table, else from the first publisher seen), or 'NAME|pkg/msg/Type[|latched]'; ['']: ride_sim's whole topic table
    storage: mcap           # bag storage: mcap or sqlite3
    overwrite: false        # replace the bag folder named by bag if it exists (only a bag folder)
    stamp: header           # bag time of a message: header (its header stamp, the sim time of its step; receive time for types without one) or receive (receive time for all)
    flush_period_s: 1.0     # put what was recorded on disk this often, s (what a kill -9 can lose; 0: only at the end)
    take_period_s: 0.005    # take the messages that have arrived this often, s, all in one batch (one wake-up per batch, not per message; a message waits at most this long in the middleware's queue, nothing is lost); 0: each as it arrives
    status_period_s: 0.2    # publish ~/status (latched: messages recorded per topic) at most this often, s
    exit_at_run_end: true   # finalise the bag and exit 0 once the run has ended: the plant's summary is in, every node publishing on the diagnostics topic has sent its summary (or left), and every topic holds what the summaries say was published or has no publisher left (false: record until SIGINT/SIGTERM)
    end_idle_s: 1.0         # after the run's end, a topic that no summary counts (an external controller's commands) is complete once the plant has left and nothing came on it for this long, s
    end_timeout_s: 30.0     # after the run's end, finalise at the latest this long after the plant has left, s, naming what is short (0: until every publisher has left)
    max_wall_time_s: 0.0    # stop recording after this much wall-clock time, s (a cap, not the run's duration; 0: no cap)
    sched_fifo_priority: 0  # SCHED_FIFO priority of every thread of the recorder, 1-99 (0: normal scheduling; ride-sim run sets it in realtime mode)
    use_sim_time: true      # ROS's own: bag time of the messages without a header stamp (the run configuration) on the run's sim time, as every stream's

player:
  ros__parameters:
    bag: ''                  # bag folder to play (required)
    rate_factor: 1.0         # playback speed: 2.0 plays twice as fast
    topics: ['']             # topics to play (['']: every topic of the bag)
    wait_for_subscribers: 0  # start once every topic has this many subscribers (0: after discovery_s and half a second for subscribers to match)
    wait_timeout_s: 30.0     # give up (exit 2) when the subscribers have not come within this, s; also how long the last messages may take to be acknowledged at the end
    discovery_s: 2.0         # look at the ROS graph this long before publishing, s: a live run there (a plant node or a run_config publisher) is refused with exit code 2
