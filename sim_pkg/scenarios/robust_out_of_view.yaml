# The band leaves the view and comes back: the ECM pans far enough to lose it.
name: robust_out_of_view
description: 'ECM yaw sweeps +-0.4 rad, the band leaves the image and re-enters it.'
duration_s: 12.0
seed: 1
camera: {width: 640, height: 480, fovy_deg: 60.0, rate_hz: 30.0}
instrument: {band_rgb: [0.0, 0.8, 0.1]}
trajectory: {preset: suture, params: {speed: 1.0, jitter_rad: 0.02}}
ecm:
  joint_positions: {yaw: 0.0, pitch: 0.0, insertion: 0.05, roll: 0.0}
  motion:
    amplitude: {yaw: 0.4}
    period_s: {yaw: 8.0}
    phase_deg: {yaw: 0.0}
    ramp_s: 0.5
