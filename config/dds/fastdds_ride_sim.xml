<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of every ride_sim node process but the recorder (ride_sim.ros.domains.isolated_ros_env
  sets FASTDDS_DEFAULT_PROFILES_FILE to this file; the recorder's is fastdds_ride_sim_recorder.xml).
  It keeps Fast DDS's two default transports, shared memory and UDPv4, and only makes the
  shared-memory queues deeper, so that a burst a reader takes late does not overflow them at
  1 kHz: best-effort samples that overflow a reader's queue in the transport, or that wait in the
  queue of a reader taken for dead, are dropped there, before any reader history sees them. It also
  announces each participant more often in its first seconds, so that nodes started a second
  apart find each other at once.
  Why and how much: bench/DESIGN_NOTES.md, "Transport queues and a reader that is not scheduled".
  Discovery protocol, locators and QoS stay the middleware's defaults, so a node without this profile
  (plain rclpy, ros2 topic echo) still talks to one with it.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>ride_sim_shm</transport_id>
        <type>SHM</type>
        <!-- bytes of samples a writer participant can have in flight (default 512 KiB) -->
        <segment_size>16777216</segment_size>
        <!-- samples waiting for one reader participant (default 512) -->
        <port_queue_capacity>32768</port_queue_capacity>
        <!-- healthy_check_timeout_ms: Fast DDS's default (1000 ms) for the loop nodes. A
             reader's port carries its creator's check, and a node killed and started again
             reuses its port: with a long check the writers keep sending into the dead one's
             queue, and the new process hears nothing for that long (24 s with 15 s). The
             recorder's profile (fastdds_ride_sim_recorder.xml) has 15 s. -->
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>ride_sim_udp</transport_id>
        <type>UDPv4</type>
        <!-- socket buffers in bytes; Linux caps them at net.core.rmem_max / wmem_max -->
        <receiveBufferSize>4194304</receiveBufferSize>
        <sendBufferSize>4194304</sendBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="ride_sim_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <!-- announce the participant every 100 ms for its first 3 s (default: 5 times in
                 0.5 s, then every 3 s): the run's nodes start up to a few seconds apart, and one
                 that missed the others' first announcements otherwise waits for their next
                 periodic one (2.5-2.7 s of each run's start-up) -->
            <initialAnnouncements>
              <count>30</count>
              <period><sec>0</sec><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>ride_sim_shm</transport_id>
          <transport_id>ride_sim_udp</transport_id>
        </userTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
