<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Loopback-only Fast DDS profile: the default for `make demo`, `make test`,
  every test and every documented command (env.sh exports it).
  * no builtin transports (they would bind every interface and multicast);
  * shared memory between processes, plus UDPv4 restricted to 127.0.0.1;
  * discovery by unicast initial peers on 127.0.0.1; maxInitialPeersRange
    sized for every node of a 5-robot mission plus CLI tools and test probes
    (the default 4 leaves later participants undiscovered).
  For a real multi-machine deployment, unset FASTRTPS_DEFAULT_PROFILES_FILE
  and FASTDDS_DEFAULT_PROFILES_FILE (or point them at a profile listing the
  robots' addresses): see README "DDS on loopback".
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>formation_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>formation_loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
        <maxInitialPeersRange>64</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="formation_loopback_only" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>formation_shm</transport_id>
          <transport_id>formation_loopback_udp</transport_id>
        </userTransports>
        <builtin>
          <!-- Announce every 0.5 s (default 3 s): a newcomer then sees running
               nodes within ~0.1 s instead of up to 3 s. Loopback only, so cheap. -->
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>500000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
          <metatrafficUnicastLocatorList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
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
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
      </rtps>
    </participant>
  </profiles>
</dds>
