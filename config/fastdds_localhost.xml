<?xml version="1.0" encoding="UTF-8" ?>
<!-- Keep DDS traffic on this machine: shared memory plus UDP on the loopback interface only.
     bubble_ros sets FASTRTPS_DEFAULT_PROFILES_FILE to this file unless BUBBLE_ROS_NETWORK=1. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>bubble_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>bubble_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="bubble_ros_localhost" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>bubble_shm</transport_id>
        <transport_id>bubble_loopback_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
