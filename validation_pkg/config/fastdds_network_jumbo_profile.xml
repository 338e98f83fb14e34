<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for pipeline nodes on several hosts joined by a jumbo-frame link (MTU 9000
  on every NIC and switch port, as 10 GbE lab networks are often set up): run_pipeline's
  network or hosts option with its jumbo option, the launch file's jumbo:=true; export it as
  FASTRTPS_DEFAULT_PROFILES_FILE on each computer for nodes you start by hand.

  The same as fastdds_network_profile.xml (read it for the why of each setting) but for
  datagrams of 8972 bytes, one 9000-byte frame less the IP and UDP headers (20 + 8), so that
  one lost packet still costs one RTPS fragment. A 640x480 rgb8 image is then about 105
  datagrams instead of about 690: on the three network namespaces of run_pipeline's hosts
  option, whose cables are veth pairs where the sender's and receivers' kernels spend their
  time per packet on the same two cores, the camera kept 29-30 Hz and the latency stamp -> pose
  p95 was 21-27 ms in 4 of 5 runs against 41-293 ms with the other profile at MTU 1500
  (docs/performance.md, "Across hosts"). On a network whose
  MTU is 1500 these datagrams would go as 7 IP fragments each, lost whole with any one of them:
  use the other profile there.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>udp_network_jumbo</transport_id>
      <type>UDPv4</type>
      <sendBufferSize>4194304</sendBufferSize>
      <receiveBufferSize>4194304</receiveBufferSize>
      <maxMessageSize>8972</maxMessageSize>
      <non_blocking_send>false</non_blocking_send>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="instrument_tracking_network_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>udp_network_jumbo</transport_id>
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
