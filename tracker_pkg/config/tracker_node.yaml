# Defaults of tracker_node (tracker_pkg). Pass with --ros-args --params-file <this file>.
# Every parameter, its range and meaning: docs/tracker.md. Hue is OpenCV (0..179).
/**:
  ros__parameters:
    image_topic: '/ECM/camera/image_raw'  # camera images (sensor-data QoS)
    camera_info_topic: '/ECM/camera/camera_info'  # camera info (intrinsics K)
    pose_topic: '/PSM1/tracker/marker_pose'  # estimates (PoseStamped, reliable)
    pose_cov_topic: '/PSM1/tracker/marker_pose_cov'  # filtered estimates with covariance
    status_topic: '/PSM1/tracker/status'  # per-frame status: tracked, predicted or lost
    overlay_topic: '/PSM1/tracker/overlay'  # overlay images (rgb8)
    frame_id: 'ECM_camera_optical'  # frame of the estimates; empty: the image header frame
    pose_queue_depth: 100  # depth of the reliable pose publisher queue
    frame_queue_size: 4  # frames waiting for the worker at most; full: the oldest is dropped
    image_transport: raw  # raw: Image on image_topic; compressed: also image_topic/compressed
    image_reliable: false  # true: images reliable (lossy links)
    publish_overlay: true  # publish the overlay image
    overlay_max_rate_hz: 10.0  # overlay publishing rate limit (wall clock); 0 = every frame
    diagnostics_period_s: 1.0  # period of /diagnostics
    opencv_threads: 1  # OpenCV worker threads (1: small regions gain nothing; 0: default)
    calibration_file: ''  # calibration YAML (depth_m, paper coefficients); empty: parameters only
    method: 'fast'  # paper (faithful) or fast (improved)
    band_h_min: 40  # band hue low bound (OpenCV 0..179); > band_h_max wraps through 0 (red)
    band_h_max: 85  # band hue high bound
    band_s_min: 90  # band saturation low bound
    band_s_max: 255  # band saturation high bound
    band_v_min: 40  # band value low bound
    band_v_max: 255  # band value high bound
    min_area_px: 90.0  # stage 1 contour area threshold (px)
    morph_op: 'open'  # morphological clean-up of the mask
    morph_kernel_px: 3  # clean-up kernel side (px)
    vm_length_px: 60.0  # V-RBR length (constant, px)
    vm_width_px: 16.0  # V-RBR width (constant, px)
    vm_min_area_px: 100.0  # stage 2 VM contour area threshold (px)
    projection: 'pinhole'  # pixels to position
    depth_m: 0.1  # working depth (m) when depth_source is fixed
    depth_source: 'cylinder'  # fixed (depth_m), band_width (f R / r) or cylinder (the caps in 3D, perspective)
    roi_margin_px: 32  # fast: search margin around the last box
    axis_source: 'shaft'  # fast: axis from the band and shaft, or band only
    centre_model: 'cylinder'  # fast: cylinder (visible-cap correction) or centroid
    shaft_s_max: 20  # fast: shaft saturation high bound (Otsu may lower it)
    shaft_v_min: 70  # fast: shaft value low bound (lowered in dim light)
    axis_radius_widths: 2.0  # fast: shaft pixels within this many band widths fit the axis
    band_length_m: 0.02  # band length (m), the model
    band_radius_m: 0.0042  # band radius (m), the model
    shaft_radius_m: 0.004  # shaft radius (m), the model
    tip_min_contrast: 25.0  # darkness contrast (0..255) that decides the tip side
    flip_confirm_frames: 3  # frames of contrary evidence before the direction flips
    max_gap_frames: 15  # lost frames after which the direction history is forgotten
    filter_jerk_psd_px: 3000000.0  # filter: white-jerk spectral density of u and v (px^2/s^5)
    filter_jerk_psd_deg: 1000000.0  # filter: white-jerk spectral density of the angle (deg^2/s^5)
    filter_sigma_px: 0.6  # filter: measurement standard deviation of u and v (px)
    filter_sigma_deg: 0.2  # filter: measurement standard deviation of the angle (deg)
    filter_gate_px: 15.0  # filter: a measurement farther from the prediction is refused (px)
    filter_gate_angle_deg: 30.0  # filter: an angle farther from the prediction is refused (deg)
    filter_max_coast_frames: 5  # filter: frames predicted without a measurement before lost
    gate_area_factor: 3.0  # a candidate's area within this factor of the band's
    gate_min_radius_px: 30.0  # smallest candidate window around the prediction (px)
    partial_policy: 'model'  # a band on the image border: model (centre from its visible end) or refuse
    partial_sigma_scale: 4.0  # a partial band's measurement standard deviation over a full band's
    camera_mode: 'mono'  # mono: image_topic; stereo: the left_* and right_* topics, triangulated
    left_image_topic: '/ECM/left/image_raw'  # stereo: left eye images
    right_image_topic: '/ECM/right/image_raw'  # stereo: right eye images
    left_camera_info_topic: '/ECM/left/camera_info'  # stereo: left eye camera info (P = K [I | 0])
    right_camera_info_topic: '/ECM/right/camera_info'  # stereo: right camera info (Tx = -fx B)
    stereo_frame_id: 'ECM_left_optical'  # stereo: frame of the estimates
    stereo_max_pending: 4  # stereo: images of one eye waiting for their partner at most
    stereo_max_age_ms: 200.0  # stereo: the longest wait for a partner behind the newest stamp
    stereo_point_sigma_px: 0.5  # stereo: standard deviation of the centre's disparity (px)
    stereo_line_sigma_px: 0.15  # stereo: standard deviation of the shaft line across it (px)
    stereo_min_epipolar_angle_deg: 10.0  # stereo: closer to the rows: axis from the band's ends
    stereo_max_row_error_px: 3.0  # stereo: the right band's row within this of the left's (px)
    instruments: ['PSM1']  # instruments tracked, each by its band colour: PSM1 (band_*, topics above), PSM2
    PSM2:  # the second instrument's band window (its default blue) and topics, when listed
      band_h_min: 101  # hue low bound (OpenCV 0..179); > band_h_max wraps through 0
      band_h_max: 125  # hue high bound
      band_s_min: 144  # saturation low bound
      band_s_max: 255  # saturation high bound
      band_v_min: 46  # value low bound
      band_v_max: 255  # value high bound
      pose_topic: '/PSM2/tracker/marker_pose'  # estimates
      pose_cov_topic: '/PSM2/tracker/marker_pose_cov'  # filtered estimates with covariance
      status_topic: '/PSM2/tracker/status'  # per-frame status
