<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Localhost-only discovery over UDPv4, without the shared-memory transport: what
  rmw_fastrtps sets up for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (no multicast, unicast
  announcements to 127.0.0.1 for up to 32 participants) less the shared memory, which
  rmw_fastrtps always adds in that mode. Used with ROS_AUTOMATIC_DISCOVERY_RANGE=
  SYSTEM_DEFAULT; see lqrfl_ros/ros/transport.py for why.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>lqrfl_udpv4</transport_id>
        <type>UDPv4</type>
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="lqrfl_localhost_udp" is_default_profile="true">
      <rtps>
        <builtin>
          <!-- A unicast locator of its own keeps the default multicast one away. -->
          <metatrafficUnicastLocatorList>
            <locator>
              <udpv4/>
            </locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>lqrfl_udpv4</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
