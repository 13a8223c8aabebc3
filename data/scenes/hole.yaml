%YAML:1.0
---
# A textured floor with a rectangular hole (800 x 600 mm, 300 mm deep) whose near edge is 1.5 m ahead.
name: hole
frames: 1
rig:
  image_width: 640
  image_height: 480
  left: { fx: 700.0, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ -0.03, 0.01, 0.0, 0.0, 0.0 ] }
  baseline_mm: 120.0
  sensor: { noise_sigma: 1.0, shot_gain: 0.02, ambient: 0.55, headlight: 0.35 }
  mount_height_mm: 300.0
  mount_pitch_deg: 12.0
materials:
  - { name: floor, type: texture, albedo: 0.5, contrast: 0.5, scale_mm: 60.0, octaves: 5 }
  - { name: pit, type: texture, albedo: 0.25, contrast: 0.5, scale_mm: 40.0, octaves: 4 }
  - { name: wall, type: texture, albedo: 0.6, contrast: 0.4, scale_mm: 150.0, octaves: 6 }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: hole, name: hole, material: pit, center_mm: [ 100.0, 1800.0 ], size_mm: [ 800.0, 600.0 ], depth_mm: 300.0 }
  - { kind: wall, name: back_wall, material: wall, from_mm: [ -3000.0, 5000.0 ], to_mm: [ 3000.0, 5000.0 ], height_mm: 2500.0 }
