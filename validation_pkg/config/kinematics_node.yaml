# Defaults of kinematics_node (ROS 2 params file): --ros-args --params-file kinematics_node.yaml
/**:
  ros__parameters:
    # MJCF model file; empty: the scene of sim_pkg (sim_pkg.model_files.scene_model_path()).
    model_path: ''
    # Arm names: topics /<psm_prefix>/measured_js, /<ecm_prefix>/measured_js; MJCF joints
    # <prefix>_<dVRK name>.
    psm_prefix: PSM1
    ecm_prefix: ECM
    # Site of the camera's optical frame; frame_id of the published poses (ECM_left_optical
    # for a stereo scenario).
    camera_frame: ECM_camera_optical
    # Stereo eyes at -b/2 and +b/2 along the mono optical x axis (m), as the simulator places
    # them for camera.stereo.baseline_m; 0.0: the model file's placement [0.0, 0.05].
    stereo_baseline_m: 0.0
    # Queue depth of the reliable joint-state subscriptions and the pose publishers [1, 100000].
    qos_depth: 100
    # PSM states kept while no ECM state has arrived yet [0, 100000].
    pending_limit: 1000
    # Period of the /diagnostics status, seconds [0.1, 60.0].
    diagnostics_period_s: 1.0
    # register_camera YAML: T_cam_rcm from it instead of the ECM joint states (the ECM topic
    # is then not subscribed); empty: the ECM chain.
    camera_registration_file: ''
