# Two instruments: PSM1 (green band) throws a stitch, PSM2 (blue band) holds, then takes the
# needle; they cross in the image, PSM2 passes in front of PSM1's band (partly, then fully
# hiding it), and each leaves the view once and comes back.
name: bimanual_suture
description: PSM1 throws while PSM2 holds the tissue; PSM2 passes in front of PSM1 and takes
  the needle; PSM1 leaves the view to the right, PSM2 to the left; fixed endoscope.
duration_s: 20.0
seed: 1
camera:
  width: 640
  height: 480
  fovy_deg: 60.0
  rate_hz: 30.0
ecm:
  joint_positions: {yaw: 0.0, pitch: 0.0, insertion: 0.05, roll: 0.0}
lighting:
  headlight_ambient: 0.25
  headlight_diffuse: 0.25
  overhead_diffuse: 0.45
  scope_light_diffuse: 0.55
  shadows: false
arms: [PSM1, PSM2]
instruments:
  PSM1:
    band_rgb: [0.0, 0.8, 0.1]
  PSM2:
    band_rgb: [0.05, 0.25, 0.9]
trajectory:
  preset: bimanual_suture
  params:
    speed: 1.0
    jitter_rad: 0.02
