<?xml version="1.0" encoding="UTF-8"?>
<!-- SPDX-FileCopyrightText: 2026 nt_event_control maintainers -->
<!-- SPDX-License-Identifier: Apache-2.0 -->
<!--
  Fast DDS without its shared-memory transport: UDP on 127.0.0.1 only, discovery by unicast to
  the participants of this host (IDs 0-31 of the domain), no multicast.  Same reach as
  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, which cannot be used with it: under LOCALHOST
  rmw_fastrtps (Jazzy) sets the transports itself (shared memory + UDP) and ignores this file and
  FASTDDS_BUILTIN_TRANSPORTS.  Use it for the process that must stay responsive when a peer on
  the same host is frozen or killed (the bridge, the plant):

    ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT \
    FASTRTPS_DEFAULT_PROFILES_FILE=<share>/nt_event_control/config/fastdds_udp_localhost.xml \
      ros2 run nt_event_control bridge ...

  Why (doc/faults_and_safety.md, "A stalled writer"): a reliable writer sends in the publishing
  thread (rmw_fastrtps' default SYNCHRONOUS mode) with the Python GIL held; its shared-memory
  push to the port of a frozen or killed peer waited 1-3 s here, and the whole process with it.
  Peers that keep shared memory still talk to this one over UDP.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_localhost</transport_id>
      <type>UDPv4</type>
      <maxInitialPeersRange>32</maxInitialPeersRange>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="nt_event_control_udp_localhost" is_default_profile="true">
    <rtps>
      <useBuiltinTransports>false</useBuiltinTransports>
      <userTransports>
        <transport_id>udp_localhost</transport_id>
      </userTransports>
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
