%YAML:1.0
---
# Seed 002 scenario 3: an obstacle closer than the near threshold, 350 mm (stop).
name: avoid_stop
frames: 1
rig:
  image_width: 640
  image_height: 480
  left: { fx: 700.0, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ -0.03, 0.01, 0.0, 0.0, 0.0 ] }
  baseline_mm: 120.0
  sensor: { noise_sigma: 1.0, shot_gain: 0.02, ambient: 0.55, headlight: 0.35 }
  mount_height_mm: 300.0
  mount_pitch_deg: 8.0
materials:
  - { name: floor, type: texture, albedo: 0.45, contrast: 0.5, scale_mm: 60.0, octaves: 5 }
  - { name: wall, type: texture, albedo: 0.6, contrast: 0.4, scale_mm: 150.0, octaves: 6 }
  - { name: blank, type: plain, albedo: 0.75 }
  - { name: box_a, type: texture, albedo: 0.55, contrast: 0.6, scale_mm: 30.0, octaves: 4, color: [ 1.0, 0.8, 0.6 ] }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: wall, name: back_wall, material: wall, from_mm: [ -3000.0, 3800.0 ], to_mm: [ 3000.0, 3800.0 ], height_mm: 2500.0 }
  - { kind: box, name: obstacle, material: box_a, center_mm: [ 0.0, 150.0, 500.0 ], size_mm: [ 300.0, 300.0, 300.0 ] }
