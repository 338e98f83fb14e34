# Robustness scenario, camera family: the default suture motion, 12 s.
name: robust_exposure
description: Over-exposure that saturates the tissue, a warm unbalanced light, a 2.2 gamma and the
  cos^4 vignetting of a wide endoscope lens.
duration_s: 12.0
seed: 1
camera:
  width: 640
  height: 480
  fovy_deg: 60.0
  rate_hz: 30.0
  exposure: 1.8
  gamma: 2.2
  white_balance: [1.15, 1.0, 0.85]
  vignetting: 0.7
ecm:
  joint_positions: {yaw: 0.0, pitch: 0.0, insertion: 0.05, roll: 0.0}
lighting:
  headlight_ambient: 0.25
  headlight_diffuse: 0.25
  overhead_diffuse: 0.45
  scope_light_diffuse: 0.55
  shadows: false
instrument:
  band_rgb: [0.0, 0.8, 0.1]
trajectory:
  preset: suture
  params:
    speed: 1.0
    jitter_rad: 0.02
