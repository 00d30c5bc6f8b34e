<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for a sim whose loop thread runs at SCHED_FIFO (parameter thread_priority; docs/node.md,
  "Real-time settings"). The threads that receive DDS traffic (the actuator commands among it) run at SCHED_FIFO
  too, above the loop: otherwise a busy real-time loop holds up the delivery of the commands it is waiting for.

      FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix catenary_ros)/share/catenary_ros/config/fastdds_realtime.xml \
          ros2 run catenary_ros sim --ros-args -p thread_priority:=80

  - Set the variable for the sim only: this is the default profile of every participant in a process that has it.
  - The same transports as Fast DDS's defaults (shared memory, then UDPv4), declared here because the reception
    threads of the built-in ones take no settings in Fast DDS 2.14 (Jazzy); declaring them turns the built-in
    ones off.
  - scheduling_policy 1 is SCHED_FIFO (Linux). The priority needs what thread_priority needs (CAP_SYS_NICE or an
    rtprio limit); without it Fast DDS logs an error and the threads keep the normal scheduler.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>catenary_shm</transport_id>
        <type>SHM</type>
        <default_reception_threads>
          <scheduling_policy>1</scheduling_policy>
          <priority>85</priority>
        </default_reception_threads>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>catenary_udp</transport_id>
        <type>UDPv4</type>
        <default_reception_threads>
          <scheduling_policy>1</scheduling_policy>
          <priority>85</priority>
        </default_reception_threads>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="catenary_realtime_reception" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>catenary_shm</transport_id>
          <transport_id>catenary_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
