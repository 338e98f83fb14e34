# Defaults of sim_node (ROS 2 params-file form). Sentinels keep the scenario's own value:
# duration_s, rate_hz, fovy_deg 0; width, height, seed -1; band_rgb all -1.
/**:
  ros__parameters:
    scenario: suture
    duration_s: 0.0
    rate_hz: 0.0
    width: -1
    height: -1
    fovy_deg: 0.0
    real_time_factor: 1.0
    seed: -1
    band_rgb: [-1.0, -1.0, -1.0]
    publish_marker_mask: true
    diagnostics_period_s: 1.0
    start_delay_s: 0.5
    min_readers: 0
    min_stream_readers: 0
    reader_timeout_s: 10.0
    linger_s: 0.5
    ack_timeout_s: 10.0
    image_transport: raw
    jpeg_quality: 90
    image_reliable: false
    publish_dvrk_topics: false
