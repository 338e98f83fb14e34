# The band seen nearly end-on, looking down the shaft: once per circle (pitch 0.62 rad, yaw 0)
# the shaft points within 7 degrees of the endoscope's line of sight to the band (the lens
# 15 mm off the shaft's axis), so the band shrinks to a crescent of about 200 px (1000 px at
# the widest point of the circle) and its in-image angle is ill-defined.
name: robust_end_on
description: The shaft points within 7 deg of the line of sight once per 4 s circle.
duration_s: 12.0
seed: 1
camera: {width: 640, height: 480, fovy_deg: 60.0, rate_hz: 30.0}
ecm:
  joint_positions: {yaw: 0.0, pitch: -0.4, insertion: 0.03, roll: 0.0}
instrument: {band_rgb: [0.0, 0.8, 0.1]}
trajectory:
  preset: circle
  params: {period_s: 4.0, yaw_amplitude_rad: 0.25, pitch_amplitude_rad: 0.12,
           yaw_centre_rad: 0.0, pitch_centre_rad: 0.5, insertion_m: 0.08,
           roll_amplitude_rad: 1.0, ramp_s: 2.0, speed: 1.0}
