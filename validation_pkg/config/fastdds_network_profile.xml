<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for pipeline nodes on several hosts (run_pipeline with its network or
  hosts option, the launch file's network:=true; export it as FASTRTPS_DEFAULT_PROFILES_FILE
  on each computer for nodes you start by hand).

  Why: between hosts there is no shared memory, and a 640x480 rgb8 image (900 KB) goes as
  many UDP datagrams. Datagrams of at most 1400 bytes fit a 1500-byte Ethernet frame, so
  that one lost packet costs one RTPS fragment (sent again: run_pipeline makes the images
  reliable on a network), not a 64 KB datagram of 45 IP fragments that is lost whole (measured
  across three network namespaces with 1 % loss: 4 of 150 images tracked with 64 KB datagrams,
  28 of 300 with 8 KB, 149 of 150 with 1400 bytes). Socket buffers of 4 MiB (the kernel's net.core.rmem_max and
  wmem_max must allow them: raise them on real computers, see the README) hold about four
  images in flight. Only UDPv4: no shared-memory transport, so the same profile behaves the
  same on one host and on several. Discovery stays multicast
  (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET) or a list of peers (ROS_STATIC_PEERS).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_network</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
      <maxMessageSize>1400</maxMessageSize>
      <non_blocking_send>false</non_blocking_send>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="instrument_tracking_network_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>udp_network</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <sendSocketBufferSize>4194304</sendSocketBufferSize>
      <listenSocketBufferSize>4194304</listenSocketBufferSize>
    </rtps>
  </participant>
  <!-- Reliable writers announce what they sent every 20 ms (Fast DDS's default: 3 s), so a
       reader asks for a lost fragment within tens of milliseconds, not seconds; readers
       answer at once. ROS QoS (reliability, history, depth) still comes from the code. -->
  <data_writer profile_name="instrument_tracking_network_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>20000000</nanosec></heartbeatPeriod>
      <nackResponseDelay><sec>0</sec><nanosec>0</nanosec></nackResponseDelay>
    </times>
  </data_writer>
  <data_reader profile_name="instrument_tracking_network_reader" is_default_profile="true">
    <times>
      <heartbeatResponseDelay><sec>0</sec><nanosec>0</nanosec></heartbeatResponseDelay>
    </times>
  </data_reader>
</profiles>
