"""The recorder's and the player's own ROS parameters, without ROS (see :mod:`ride_sim.nodeparams`).

Both nodes also read the run parameter ``executor`` (recorder) and tolerate every other run
parameter of the file's ``/**`` section (model, road, rate_hz, ...), which they do not use.
"""

from __future__ import annotations

from .nodeparams import NodeParameter

RECORDER = (
    NodeParameter("bag", "", "bag folder to create; '': a new folder ride_sim_YYYY_MM_DD-HH_MM_SS in the working "
                             "directory (as ros2 bag record; an existing folder is never replaced unless overwrite)"),
    NodeParameter("topics", [""], "what to record: topic names (the type from ride_sim's topic table, else from the "
                                  "first publisher seen), or 'NAME|pkg/msg/Type[|latched]'; ['']: ride_sim's whole "
                                  "topic table"),
    NodeParameter("storage", "mcap", "bag storage: mcap or sqlite3"),
    NodeParameter("overwrite", False, "replace the bag folder named by bag if it exists (only a bag folder)"),
    NodeParameter("stamp", "header", "bag time of a message: header (its header stamp, the sim time of its step; "
                                     "receive time for types without one) or receive (receive time for all)"),
    NodeParameter("flush_period_s", 1.0, "put what was recorded on disk this often, s (what a kill -9 can lose; "
                                         "0: only at the end)"),
    NodeParameter("status_period_s", 0.2, "publish ~/status (latched: messages recorded per topic) at most this "
                                          "often, s"),
    NodeParameter("exit_at_run_end", True, "finalise the bag and exit 0 once the run has ended: the plant's summary "
                                           "is in and every topic holds what it says was published or has no "
                                           "publisher left (false: record until SIGINT/SIGTERM)"),
    NodeParameter("end_idle_s", 1.0, "after the run's end, a topic that no summary counts (the commands) is complete "
                                     "once the plant has left and nothing came on it for this long, s"),
    NodeParameter("end_timeout_s", 30.0, "after the run's end, finalise at the latest this long after the plant has "
                                         "left, s, naming what is short (0: until every publisher has left)"),
    NodeParameter("max_wall_time_s", 0.0, "stop recording after this much wall-clock time, s (a cap, not the run's "
                                          "duration; 0: no cap)"),
    NodeParameter("sched_fifo_priority", 0, "SCHED_FIFO priority of every thread of the recorder, 1-99 "
                                            "(0: normal scheduling; ride-sim run sets it in realtime mode)"),
)

PLAYER = (
    NodeParameter("bag", "", "bag folder to play (required)"),
    NodeParameter("rate_factor", 1.0, "playback speed: 2.0 plays twice as fast"),
    NodeParameter("topics", [""], "topics to play (['']: every topic of the bag)"),
    NodeParameter("wait_for_subscribers", 0, "start once every topic has this many subscribers (0: after "
                                             "discovery_s and half a second for subscribers to match)"),
    NodeParameter("wait_timeout_s", 30.0, "give up (exit 2) when the subscribers have not come within this, s"),
    NodeParameter("discovery_s", 2.0, "look at the ROS graph this long before publishing, s: a live run there (a "
                                      "plant node or a run_config publisher) is refused with exit code 2"),
)
