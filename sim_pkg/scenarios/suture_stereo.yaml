# The default scenario seen by the stereo endoscope: the suture motion of `suture`, two
# parallel rectified eyes at the dVRK Classic 12 mm endoscope's baseline.
name: suture_stereo
description: Needle-throw arcs on the right and the left, with wrist and roll motion, pauses
  and reversals, seen by a stereo endoscope (left and right images, one stamp per pair).
duration_s: 20.0
seed: 1
camera:
  width: 640
  height: 480
  fovy_deg: 60.0
  rate_hz: 30.0
  stereo:
    baseline_m: 0.0055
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
