# Surgical smoke: fog in front of the tissue and drifting translucent puffs; blood pooled.
name: robust_smoke
description: Fog from 5 cm, two drifting smoke puffs, a pool of blood on the tissue.
duration_s: 12.0
seed: 1
camera: {width: 640, height: 480, fovy_deg: 60.0, rate_hz: 30.0}
instrument: {band_rgb: [0.0, 0.8, 0.1]}
trajectory: {preset: suture, params: {speed: 1.0, jitter_rad: 0.02}}
scene:
  fog: {start_m: 0.05, end_m: 0.45, rgb: [0.85, 0.85, 0.82]}
  objects:
    - kind: smoke
      frame: scene
      path:
        - {t_s: 0.0, xyz_m: [-0.04, 0.01, 0.09]}
        - {t_s: 6.0, xyz_m: [0.04, 0.0, 0.1]}
        - {t_s: 12.0, xyz_m: [-0.04, 0.01, 0.09]}
    - {kind: smoke, frame: scene, size_m: [0.015], alpha: 0.25, xyz_m: [0.02, 0.03, 0.1]}
    - {kind: blood, frame: scene, xyz_m: [0.01, 0.045, 0.13], euler_deg: [45.0, 0.0, 0.0]}
