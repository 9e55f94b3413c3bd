<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults for anat_control's nodes (their runtime sets FASTRTPS_DEFAULT_PROFILES_FILE
  to this file unless it is already set). A reliable writer learns what its readers are missing
  from their answers to its heartbeats; Fast DDS's default heartbeat period is 3 s, so a reader
  that stalled (a recorder on a busy disk) got its lost samples back only seconds later, and a
  node could not wait at exit until its last samples were acknowledged. 50 ms fixes both.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="anat_control_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
