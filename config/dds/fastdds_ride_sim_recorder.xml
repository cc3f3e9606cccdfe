<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile of ride_sim's recorder process: ride-sim run sets FASTDDS_DEFAULT_PROFILES_FILE
  to this file for the recorder and to fastdds_ride_sim.xml for every other node. The same as
  fastdds_ride_sim.xml (the default transports, deeper shared-memory queues, announcements) except
  the dead-reader check of the recorder's own port: 15 s instead of Fast DDS's 1 s, so that a
  recorder not scheduled for up to 15 s at 1 kHz loses nothing in the transport, and is still
  sent its messages afterwards. A reader's port carries the check of the process that created
  it, so this setting concerns only what is sent to the recorder.
  Why and how much: bench/DESIGN_NOTES.md, "Transport queues and a reader that is not scheduled".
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
        <!-- how long a reader may not take from its queue before writers drop the whole queue
             as a dead reader's, and send it nothing more (default 1000 ms; checked once a
             second): as long as the queue above holds, about 15 s of the recorder's input -->
        <healthy_check_timeout_ms>15000</healthy_check_timeout_ms>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>ride_sim_udp</transport_id>
        <type>UDPv4</type>
        <!-- socket buffers in bytes; Linux caps them at net.core.rmem_max / wmem_max -->
        <receiveBufferSize>4194304</receiveBufferSize>
        <sendBufferSize>4194304</sendBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="ride_sim_recorder_participant" is_default_profile="true">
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
