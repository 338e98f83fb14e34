<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for pipeline nodes on several hosts (run_pipeline with its network or
  hosts option, the launch file's network:=true; export it as FASTRTPS_DEFAULT_PROFILES_FILE
  on each computer for nodes you start by hand).

  Why: between hosts there is no shared memory; a 640x480 rgb8 image (900 KB) goes as about
  15 UDP datagrams of up to 64 KB, each cut by IP into 1500-byte fragments, and a datagram
  is lost when a single fragment is. Socket buffers of 4 MiB (the kernel's net.core.rmem_max
  and wmem_max must allow them: raise them on real computers, see the README) hold four
  images in flight, where the default buffers drop most of a 30 Hz stream. Only UDPv4: no
  shared-memory transport, so the same profile behaves the same on one host and on several.
  Discovery stays multicast (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET, the default) or a list of
  peers (ROS_STATIC_PEERS).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_network</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
      <maxMessageSize>65500</maxMessageSize>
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
</profiles>
