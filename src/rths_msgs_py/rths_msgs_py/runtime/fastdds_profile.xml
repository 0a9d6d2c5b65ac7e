<?xml version="1.0" encoding="UTF-8"?>
<!--
  The Fast DDS profile of every rths node process (rths_msgs_py.runtime.transports).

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

  Nack suppression 10 ms (Fast DDS: 0 s), for every writer rmw makes. Each writer keeps a
  suppression timer for each reliable reader in another process; the first sample it sends to
  that reader while the timer is idle arms it, by waking Fast DDS's event thread, and when it
  fires every sample sent meanwhile becomes one the reader may ask for again. Until then a
  request for such a sample (a negative acknowledgement) is dropped. With 0 s the timer fires
  at once and is idle again by the next write, so every loop write woke the event thread (a
  futex wake, and that thread taking the writer's lock on the other core); with 10 ms it is
  woken at most a hundred times a second for each writer and reader. A lost sample is still
  sent again: its reader asks for it after a heartbeat (50 ms); when that request falls inside
  the window it is dropped and the next heartbeat's is answered, about 65 ms after the loss at
  worst, against 60 ms with 0 s, far inside ACK_WAIT_S. Fast DDS's own discovery writers use
  10-11 ms.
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
