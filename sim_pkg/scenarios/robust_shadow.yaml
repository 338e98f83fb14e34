# A light beside the lens casts shadows, and a second instrument's shaft between that light
# and the band sweeps its shadow across the band (without hiding the band from the camera).
name: robust_shadow
description: Side light with shadows (slow to render), a second tool casts its shadow on the band.
duration_s: 6.0
seed: 1
camera: {width: 640, height: 480, fovy_deg: 60.0, rate_hz: 30.0}
instrument: {band_rgb: [0.0, 0.8, 0.1]}
trajectory: {preset: suture, params: {speed: 1.0, jitter_rad: 0.02}}
lighting:
  overhead_diffuse: 0.2
  side_light:
    enabled: true
    intensity: 1.5
    castshadow: true
    pos_m: [0.1, 0.0, 0.05]
    aim_m: [0.0, 0.01, 0.11]
    cutoff_deg: 40.0
scene:
  objects:
    - kind: rod
      frame: marker
      euler_deg: [90.0, 0.0, 0.0]
      path:
        - {t_s: 0.0, xyz_m: [0.03, -0.03, -0.017]}
        - {t_s: 3.0, xyz_m: [0.03, 0.03, -0.017]}
        - {t_s: 6.0, xyz_m: [0.03, -0.03, -0.017]}
      loop_s: 6.0
