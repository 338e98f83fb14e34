# The endoscope's light as in surgery: a strong spot at the lens that falls off with distance,
# warm, over-driven (saturating highlights); the overhead light dimmed.
name: robust_light
description: Scope light 2.5x with inverse-square falloff and a warm tint; dim overhead.
duration_s: 12.0
seed: 1
camera: {width: 640, height: 480, fovy_deg: 60.0, rate_hz: 30.0}
instrument: {band_rgb: [0.0, 0.8, 0.1]}
trajectory: {preset: suture, params: {speed: 1.0, jitter_rad: 0.02}}
lighting:
  overhead_diffuse: 0.15
  scope_light:
    rgb: [1.0, 0.9, 0.75]
    intensity: 2.5
    attenuation: [0.3, 0.0, 50.0]
    cutoff_deg: 50.0
    exponent: 4.0
