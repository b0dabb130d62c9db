<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Loopback-only Fast DDS profile: the default for `make demo`, `make test`,
  every test and every documented command (env.sh exports it).
  * no builtin transports (they would bind every interface and multicast);
  * shared memory between processes, plus UDPv4 restricted to 127.0.0.1;
  * discovery by unicast initial peers on 127.0.0.1; maxInitialPeersRange
    sized for every node of a 5-robot mission plus CLI tools and test probes
    (the default 4 leaves later participants undiscovered);
  * 4 MiB UDP receive buffers (discovery bursts overflowed the default).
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
        <!-- 4 MiB (net.core.rmem_max here; the kernel caps a larger request) instead of the OS
             default 208 KiB: every participant's start floods the others with discovery, and in
             tests/test_faults.py's three short tests the kernel dropped 940-1 084 loopback
             datagrams per run for full receive buffers (/proc/net/snmp Udp RcvbufErrors, 3 runs
             each side by side, session 10); with 4 MiB: 0, 0, 0. -->
        <receiveBufferSize>4194304</receiveBufferSize>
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
          <!-- A restarted node must be matched fast (issue 8: rejoin within 2 s).
               Initial announcements 10 x 50 ms (default 5 x 100 ms), then every
               0.2 s (default 3 s; 0.5 s until session 6). Measured in session 6,
               tests/test_faults.py: the restarted follower controller's first
               command reached the watcher 1.9-2.0 s after its process started
               with 0.5 s, 0.7-0.9 s with these values (it had published at
               ~1.0 s: the rest was discovery). Loopback only, so cheap. -->
          <discovery_config>
            <initialAnnouncements>
              <count>10</count>
              <period>
                <sec>0</sec>
                <nanosec>50000000</nanosec>
              </period>
            </initialAnnouncements>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>200000000</nanosec>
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
