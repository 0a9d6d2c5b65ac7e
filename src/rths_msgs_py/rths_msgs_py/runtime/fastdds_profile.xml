<?xml version="1.0" encoding="UTF-8"?>
<!--
  The Fast DDS profile of every rths node process (rths_msgs_py.runtime.ros.use_rths_transports).

  Shared memory with a deep port queue, and UDPv4 as Fast DDS has them by default. A reader's
  shared-memory port holds 512 messages by default; a lock-step loop can run ahead of the
  recorder by more than that (five loop topics at 4096 Hz), and a message pushed into a full
  port is dropped, to be sent again only after the writer's next heartbeat: a process that
  ends meanwhile takes those messages with it (measured: up to 575 steps of a topic missing
  from a bag). 16384 messages hold more than three seconds of the loop. Every writer sends a
  heartbeat every 50 ms (Fast DDS: 3 s), so that a message lost anyway is asked for and sent
  again well inside the acknowledgement wait of a process's close (ACK_WAIT_S, 1.5 s).

  A participant announces itself 50 times 0.1 s apart when it starts (Fast DDS: 5 times), then
  every 3 s as Fast DDS does. One that starts after another is known to it at once, but learns
  of the other only from the other's next announcement: with Fast DDS's 5 initial ones a loop
  process started beside the recorder waited for the recorder's periodic one (1.5-2.4 s
  measured) before its first publisher matched; the processes of a run start within a few
  seconds of each other, inside the other's 5 s of initial announcements. The period itself
  stays 3 s: each announcement is 64 UDP sends that a loop write of the same process waits
  for (docs/performance.md), and a shorter period would put them in the run.

  A writer ignores a reader's negative acknowledgement of a sample sent less than 10 ms before
  (nack suppression; Fast DDS: 0 s). Each sample sent to a reliable reader of another process
  re-arms that reader's suppression timer, and an idle timer is re-armed by waking Fast DDS's
  event thread: with 0 s it is idle again at once, so every loop write woke that thread (a
  futex wake, and the thread taking the writer's locks on the other core). With 10 ms it is
  woken at most a hundred times a second per reader. A sample that is lost is still sent
  again: its reader asks for it after the next heartbeat, 50 ms at most, as before; what is
  no longer answered is a request made while the sample may still be on its way.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>rths_shm</transport_id>
      <type>SHM</type>
      <segment_size>16777216</segment_size>
      <port_queue_capacity>16384</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>rths_udp</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="rths" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>rths_shm</transport_id>
        <transport_id>rths_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>50</count>
            <period>
              <sec>0</sec>
              <nanosec>100000000</nanosec>
            </period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="rths_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
      <nackSupressionDuration>
        <sec>0</sec>
        <nanosec>10000000</nanosec>
      </nackSupressionDuration>
    </times>
  </data_writer>
</profiles>
