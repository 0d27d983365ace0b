<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile of this stack's local graphs (ftc_common.discovery): discovery
  and data over UDPv4 on the loopback interface only, no shared-memory transport.

  Used with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT, so that rmw_fastrtps takes the
  transports from this profile. Not ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST: with it rmw_fastrtps
  replaces the transports by its own, shared memory included, and a process killed while it
  writes leaves /dev/shm/fastrtps_* segments that crash or silence the other participants
  (docs/ros-on-pip.md, trap 8).
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>ftc_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="ftc_loopback_participant" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>ftc_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
