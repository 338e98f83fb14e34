# Every condition family at once, each at a moderate severity: camera (noise, exposure,
# colour, vignetting, lens, blur, defocus, JPEG, dropped frames), light, materials,
# occluders, distractors, smoke and blood, and a moving endoscope.
name: hard
description: All condition families combined at moderate severity.
duration_s: 12.0
seed: 1
camera:
  width: 640
  height: 480
  fovy_deg: 60.0
  rate_hz: 30.0
  exposure_time_s: 0.01
  exposure: 0.5
  gain: 2.0
  full_well_e: 8000
  read_noise_e: 4.0
  white_balance: [1.08, 1.0, 0.92]
  vignetting: 0.4
  distortion: [-0.15, 0.05, 0.0, 0.0, 0.0]
  defocus_radius_px: 1.0
  jpeg_quality: 75
  drop_probability: 0.02
ecm:
  joint_positions: {yaw: 0.0, pitch: 0.0, insertion: 0.05, roll: 0.0}
  motion:
    amplitude: {yaw: 0.03, pitch: 0.025, insertion: 0.005, roll: 0.08}
    period_s: {yaw: 7.0, pitch: 9.0, insertion: 11.0, roll: 13.0}
    ramp_s: 1.0
lighting:
  overhead_diffuse: 0.2
  scope_light:
    rgb: [1.0, 0.92, 0.8]
    intensity: 1.8
    attenuation: [0.5, 0.0, 30.0]
    exponent: 3.0
materials:
  shaft: {specular: 0.9, shininess: 0.9}
  jaws: {specular: 0.9, shininess: 0.9}
  tissue: {rgb: [0.8, 0.4, 0.4], specular: 0.6, shininess: 0.7, texture: noise,
           texture_contrast: 0.25, texture_scale_m: 0.005}
instrument: {band_rgb: [0.0, 0.8, 0.1]}
trajectory: {preset: suture, params: {speed: 1.0, jitter_rad: 0.02}}
scene:
  fog: {start_m: 0.06, end_m: 0.5, rgb: [0.85, 0.85, 0.82]}
  objects:
    - kind: flap
      frame: marker
      path:
        - {t_s: 0.0, xyz_m: [-0.06, 0.0, -0.02]}
        - {t_s: 2.0, xyz_m: [0.0, 0.0, -0.02]}
        - {t_s: 2.5, xyz_m: [0.0, 0.0, -0.02]}
        - {t_s: 4.5, xyz_m: [0.06, 0.0, -0.02]}
      loop_s: 8.0
    - {kind: patch, frame: scene, xyz_m: [0.025, 0.03, 0.125], visible: [[5.0, 9.0]]}
    - {kind: smoke, frame: scene, xyz_m: [-0.03, 0.01, 0.09]}
    - {kind: blood, frame: scene, xyz_m: [0.01, 0.045, 0.13], euler_deg: [45.0, 0.0, 0.0]}
