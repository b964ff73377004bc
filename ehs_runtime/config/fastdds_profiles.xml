<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS defaults every ehs_ppc process starts with (ehs_runtime.dds_profile):
  a writer's periodic heartbeat every 100 ms instead of Fast DDS's 3 s. A reliable reader
  acknowledges what it holds only when a heartbeat asks, so waiting for every reader to
  acknowledge a run's last samples (the lockstep plant's end of run, every process's exit)
  took up to 3 s; now up to about 0.1 s. The ROS QoS of each topic is unchanged (rmw_fastrtps
  applies it over this profile). Set FASTRTPS_DEFAULT_PROFILES_FILE to use a file of your own.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="ehs_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
