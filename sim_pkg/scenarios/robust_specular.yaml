# Specular metal on shaft and jaws (highlights that saturate) and wet, shiny tissue.
name: robust_specular
description: Mirror-like shaft and jaws, wet tissue with a seeded noise texture.
duration_s: 12.0
seed: 1
camera: {width: 640, height: 480, fovy_deg: 60.0, rate_hz: 30.0}
instrument: {band_rgb: [0.0, 0.8, 0.1]}
trajectory: {preset: suture, params: {speed: 1.0, jitter_rad: 0.02}}
lighting:
  scope_light: {intensity: 1.2, specular: 1.0}
materials:
  shaft: {specular: 1.0, shininess: 1.0, reflectance: 0.3}
  jaws: {specular: 1.0, shininess: 1.0}
  tissue: {rgb: [0.78, 0.36, 0.36], specular: 0.9, shininess: 0.9, reflectance: 0.1,
           texture: noise, texture_contrast: 0.3, texture_scale_m: 0.004}
