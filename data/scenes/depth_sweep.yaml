%YAML:1.0
---
# A large textured target plane facing the rig, stepping from 260 mm to 2800 mm over 25 frames
# (for the cubic depth-model fit of seed 002).
name: depth_sweep
frames: 25
fps: 1
rig:
  image_width: 640
  image_height: 480
  left: { fx: 700.0, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ -0.03, 0.01, 0.0, 0.0, 0.0 ] }
  baseline_mm: 120.0
  sensor: { noise_sigma: 1.0, shot_gain: 0.02, ambient: 0.55, headlight: 0.35 }
rig_pose: { position_mm: [ 0.0, 1000.0, 0.0 ] }
materials:
  - { name: target, type: texture, albedo: 0.5, contrast: 0.6, scale_mm: 40.0, octaves: 6 }
objects:
  - { kind: quad, name: target, material: target, center_mm: [ 0.0, 1000.0, 260.0 ], size_mm: [ 6000.0, 4500.0 ], path_to_mm: [ 0.0, 1000.0, 2800.0 ] }
