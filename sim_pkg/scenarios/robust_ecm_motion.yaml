# The endoscope moves: pan, tilt, insertion and roll by ramped sinusoids.
name: robust_ecm_motion
description: ECM pans, tilts, inserts and rolls while the instrument sutures.
duration_s: 12.0
seed: 1
camera: {width: 640, height: 480, fovy_deg: 60.0, rate_hz: 30.0}
instrument: {band_rgb: [0.0, 0.8, 0.1]}
trajectory: {preset: suture, params: {speed: 1.0, jitter_rad: 0.02}}
ecm:
  joint_positions: {yaw: 0.0, pitch: 0.0, insertion: 0.05, roll: 0.0}
  motion:
    amplitude: {yaw: 0.05, pitch: 0.04, insertion: 0.008, roll: 0.15}
    period_s: {yaw: 7.0, pitch: 9.0, insertion: 11.0, roll: 13.0}
    ramp_s: 1.0
