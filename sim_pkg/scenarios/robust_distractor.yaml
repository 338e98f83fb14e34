# Band-coloured things in view: a green patch on the tissue, a suture thread and a clip
# that appear and disappear, and gauze that hides the band for 10 frames (then 20) while
# the patch is in view.
name: robust_distractor
description: Green patch, thread and clip come and go; gauze hides the band meanwhile.
duration_s: 12.0
seed: 1
camera: {width: 640, height: 480, fovy_deg: 60.0, rate_hz: 30.0}
instrument: {band_rgb: [0.0, 0.8, 0.1]}
trajectory: {preset: suture, params: {speed: 1.0, jitter_rad: 0.02}}
scene:
  objects:
    - {kind: patch, frame: scene, xyz_m: [0.025, 0.03, 0.125], visible: [[2.0, 5.0], [8.0, 11.0]]}
    - {kind: thread, frame: scene, xyz_m: [-0.03, 0.02, 0.12], euler_deg: [0.0, 70.0, 20.0],
       visible: [[1.0, 7.0]]}
    - {kind: clip, frame: scene, xyz_m: [0.0, 0.035, 0.12], visible: [[4.0, 10.0]]}
    - {kind: gauze, frame: marker, size_m: [0.012, 0.012, 0.001], xyz_m: [0.0, 0.0, -0.02],
       visible: [[3.0, 3.333], [9.0, 9.667]]}
