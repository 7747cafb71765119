<?xml version="1.0" encoding="UTF-8" ?>
<!-- planar_robot's Fast DDS profile (FASTRTPS_DEFAULT_PROFILES_FILE; the demo and the tests set
     it unless it is set already): a new participant announces itself every 0.1 s for its first
     2 s, then every 0.2 s, so that nodes started one after the other match in well under a
     second on loopback instead of up to about 3 s (Fast DDS's defaults: 5 x 0.1 s, then 3 s).
     Discovery only: transports, QoS and ROS_AUTOMATIC_DISCOVERY_RANGE are left as they are. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="planar_robot" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <initialAnnouncements><count>20</count><period><sec>0</sec><nanosec>100000000</nanosec></period></initialAnnouncements>
          <leaseAnnouncement><sec>0</sec><nanosec>200000000</nanosec></leaseAnnouncement>
          <leaseDuration><sec>5</sec><nanosec>0</nanosec></leaseDuration>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
