"""Camera registration: T_cam_rcm from the tracked marker and the PSM joint states."""
