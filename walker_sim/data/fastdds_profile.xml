<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults for compass_walker's processes (ros_runtime.RosSession loads this file unless
  FASTRTPS_DEFAULT_PROFILES_FILE or FASTDDS_DEFAULT_PROFILES_FILE is set).

  A reliable writer learns that its samples arrived only from the ACKNACKs that answer its
  heartbeats. Fast DDS's default heartbeat period (3 s) makes Publisher.wait_for_all_acked, which
  the lockstep simulator uses to bound how far it runs ahead of its slowest reliable subscriber,
  take up to seconds, and makes a subscriber that was stopped (SIGSTOP) wait as long for the
  repair of what it missed. 5 ms keeps both at a few milliseconds; heartbeats are only sent
  while samples are unacknowledged.

  Two writer defaults cost a thread wake-up per sample and reader at 500 Hz (measured on the
  lockstep stack, bench/stack_bench.py; docs/topics.md):
  * heartbeat piggyback: once a KEEP_LAST history is full (queue_depth samples, 2 s at 500 Hz),
    Fast DDS appends a HEARTBEAT to every DATA, and every reader answers each with an ACKNACK
    (its event thread wakes to send it, the writer's receive thread wakes to process it). The
    periodic 5 ms heartbeat above is what the acknowledgement points and repairs need.
  * nack suppression 0 s: every sample sent restarts a per-reader timer that expires at once, a
    wake-up of the writer's event thread per sample and reader (and contention for the writer's
    lock with the publishing thread). 5 ms: a NACK for a sample sent less than 5 ms ago is
    ignored (the reader asks again at the next heartbeat), and the timer is restarted at most
    every 5 ms.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <publisher profile_name="compass_walker_publisher" is_default_profile="true">
    <qos>
      <disable_heartbeat_piggyback>true</disable_heartbeat_piggyback>
    </qos>
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>5000000</nanosec></heartbeatPeriod>
      <nackSupressionDuration><sec>0</sec><nanosec>5000000</nanosec></nackSupressionDuration>
    </times>
  </publisher>
  <!-- A reader answers a heartbeat at once (default: after 5 ms), so an acknowledgement point of
       the lockstep simulator waits about half a heartbeat period, not a heartbeat period more. -->
  <subscriber profile_name="compass_walker_subscriber" is_default_profile="true">
    <times>
      <heartbeatResponseDelay><sec>0</sec><nanosec>0</nanosec></heartbeatResponseDelay>
    </times>
  </subscriber>
</profiles>
