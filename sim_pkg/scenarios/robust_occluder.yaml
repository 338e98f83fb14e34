# A tissue flap and a second instrument's shaft cross the band on a schedule.
name: robust_occluder
description: A tissue flap passes over the band twice; a second tool sweeps across it.
duration_s: 12.0
seed: 1
camera: {width: 640, height: 480, fovy_deg: 60.0, rate_hz: 30.0}
instrument: {band_rgb: [0.0, 0.8, 0.1]}
trajectory: {preset: suture, params: {speed: 1.0, jitter_rad: 0.02}}
scene:
  objects:
    - kind: flap
      frame: marker
      path:
        - {t_s: 0.0, xyz_m: [-0.06, 0.0, -0.02]}
        - {t_s: 2.0, xyz_m: [0.0, 0.0, -0.02]}
        - {t_s: 3.0, xyz_m: [0.0, 0.0, -0.02]}
        - {t_s: 5.0, xyz_m: [0.06, 0.0, -0.02]}
      loop_s: 6.0
    - kind: rod
      frame: scene
      euler_deg: [90.0, 0.0, 0.0]
      path:
        - {t_s: 6.0, xyz_m: [-0.05, 0.0, 0.09]}
        - {t_s: 9.0, xyz_m: [0.05, 0.0, 0.09]}
        - {t_s: 12.0, xyz_m: [-0.05, 0.0, 0.09]}
