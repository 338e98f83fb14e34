# Defaults of recorder_node (ROS 2 params file): --ros-args --params-file recorder_node.yaml
/**:
  ros__parameters:
    # Bag directory to create (rosbag2 layout: NAME/metadata.yaml, NAME/NAME_0.mcap). Must not
    # exist; run_pipeline passes it. Empty: the node refuses to start.
    output: ''
    # Topics to record; each is subscribed when its first publisher appears. The recorded set
    # of the contract; add /PSM1/tracker/overlay to record the overlay images too.
    topics:
      - /ECM/camera/image_raw
      - /ECM/camera/image_raw/compressed
      - /ECM/camera/camera_info
      - /PSM1/measured_js
      - /PSM1/jaw/measured_js
      - /ECM/measured_js
      - /ECM/left/image_raw
      - /ECM/left/camera_info
      - /ECM/right/image_raw
      - /ECM/right/camera_info
      - /PSM1/truth/marker_pose
      - /PSM1/truth/tool_tip_pose
      - /PSM1/truth/marker_mask
      - /PSM1/truth/marker_mask/compressed
      - /PSM1/tracker/marker_pose
      - /PSM1/tracker/marker_pose_cov
      - /PSM1/tracker/status
      - /diagnostics
      - /clock
      - /PSM2/measured_js
      - /PSM2/jaw/measured_js
      - /PSM2/truth/marker_pose
      - /PSM2/truth/tool_tip_pose
      - /PSM2/truth/marker_mask
      - /PSM2/truth/marker_mask/compressed
      - /PSM2/tracker/marker_pose
      - /PSM2/tracker/marker_pose_cov
      - /PSM2/tracker/status
    # History depth of the recording subscriptions [1, 100000].
    qos_depth: 1000
    # Graph poll for new topics and publishers, seconds [0.05, 10.0].
    discovery_period_s: 0.25
    # Period of the /diagnostics status, seconds [0.1, 60.0].
    diagnostics_period_s: 1.0
    # A chunk is written at least this often: the most a SIGKILL loses, seconds [0.05, 10.0].
    chunk_interval_s: 0.5
    # A chunk is written when its uncompressed size exceeds this, MiB [0.01, 1024.0].
    chunk_size_mb: 4.0
    # Chunk compression: zstd or none.
    compression: zstd
    # zstd level [1, 22]. 2: on rendered frames 2.2x faster than 1 and 3x smaller; on noisy
    # camera images 1 is fastest (2.2x faster than 2). See docs/recordings.md, Performance.
    compression_level: 2
    # Messages waiting for the writer thread beyond which new ones are dropped [1, 10000000].
    max_queue_messages: 10000
    # Bytes waiting for the writer thread beyond which new ones are dropped, MiB [1.0, 65536.0].
    max_queue_mb: 512.0
