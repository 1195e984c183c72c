<?xml version="1.0" encoding="UTF-8" ?>
<!--
  biped_balance: Fast DDS (2.14) profile that keeps all DDS traffic on this machine.
  Use: export FASTRTPS_DEFAULT_PROFILES_FILE=<share>/biped_balance/config/fastdds_localhost.xml
       export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
       export ROS_DOMAIN_ID=<a private id>
  - built-in transports off: only the two transports below exist;
  - UDPv4 bound to the loopback interface only (interfaceWhiteList 127.0.0.1);
  - shared memory (SHM) for data between processes of this host;
  - discovery by unicast to the initial peer 127.0.0.1 (metatraffic unicast locator on
    127.0.0.1, so no multicast listening or sending locator is created).
  Ports are left to Fast DDS (well-known ports of the domain and participant id).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>biped_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>biped_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="biped_balance_localhost" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>biped_udp_loopback</transport_id>
          <transport_id>biped_shm</transport_id>
        </userTransports>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
        <builtin>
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
      </rtps>
    </participant>
  </profiles>
</dds>
