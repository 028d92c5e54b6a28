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
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <publisher profile_name="compass_walker_publisher" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>5000000</nanosec></heartbeatPeriod>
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
