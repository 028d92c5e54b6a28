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
  <!-- Every participant listens on UDP only: its unicast locators (user data and, derived from
       them, discovery) are UDPv4 on every interface, so it has no shared-memory port of its own.
       Why: Fast DDS 2.14 marks a shared-memory port whose listener has not moved for
       healthy_check_timeout_ms (1 s) as broken; the writers' processes then delete it and create
       a new one under the same name at each send, and the reader re-creates it when it runs
       again. These re-creations race: about 1 in 10 frozen-recorder test runs (SIGSTOP 2-4 s)
       hung, and in a hung one (examined 2026-12-20) the resumed recorder's listener thread waited
       on a segment that had been unlinked (/proc/<pid>/maps: "fastrtps_port51665 (deleted)")
       while every writer sent into a new one with no listener: nothing reached the recorder
       again, so nothing was acknowledged.
       rmw_fastrtps adds its own shared-memory transport with the default timeout under
       ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, so the timeout cannot be lengthened here (and a
       longer stall would still hit it). A stalled UDP reader only overflows its socket buffer;
       what was dropped is repaired after the next heartbeat. The shared-memory transport stays
       for sending to processes that do not load this file. -->
  <participant profile_name="compass_walker_participant" is_default_profile="true">
    <rtps>
      <!-- A new participant announces itself 20 times 100 ms apart (Fast DDS: 5 times), then every
           3 s (the lease announcement). Beside two CPU hogs, a node already running missed all 5
           of a starting node's announcements in 6 of 20 starts (measured 2026-12-22: it saw the
           new node after 3.3-3.5 s instead of 0.5-0.8 s); a volatile test reader matched with
           the controller only after a short run had ended gets none of its commands (one way
           test_controller_gate failed in CI). With 20: 0 of 26. -->
      <builtin>
        <discovery_config>
          <initialAnnouncements>
            <count>20</count>
            <period><sec>0</sec><nanosec>100000000</nanosec></period>
          </initialAnnouncements>
        </discovery_config>
      </builtin>
      <defaultUnicastLocatorList>
        <locator><udpv4/></locator>
      </defaultUnicastLocatorList>
    </rtps>
  </participant>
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
