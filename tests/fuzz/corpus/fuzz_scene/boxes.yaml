%YAML:1.0
---
# Textured boxes (>= 10 cm tall) between 0.3 and 3 m on a textured floor, two of them side by side at
# the same distance, in front of a wall with a blank (textureless) patch for the disparity
# "confident wrong" test.
name: boxes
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
  - { name: box_b, type: texture, albedo: 0.5, contrast: 0.6, scale_mm: 25.0, octaves: 4, color: [ 0.7, 0.85, 1.0 ] }
  - { name: box_c, type: texture, albedo: 0.6, contrast: 0.5, scale_mm: 40.0, octaves: 4, color: [ 0.8, 1.0, 0.7 ] }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: wall, name: back_wall, material: wall, from_mm: [ -3000.0, 3800.0 ], to_mm: [ 3000.0, 3800.0 ], height_mm: 2500.0 }
  - { kind: quad, name: blank_patch, material: blank, center_mm: [ 500.0, 700.0, 3790.0 ], size_mm: [ 900.0, 700.0 ] }
  - { kind: box, name: near_box, material: box_a, center_mm: [ -60.0, 60.0, 450.0 ], size_mm: [ 120.0, 120.0, 120.0 ], yaw_deg: 15.0 }
  - { kind: box, name: pair_left, material: box_b, center_mm: [ -350.0, 150.0, 1500.0 ], size_mm: [ 250.0, 300.0, 250.0 ] }
  - { kind: box, name: pair_right, material: box_c, center_mm: [ 350.0, 150.0, 1500.0 ], size_mm: [ 250.0, 300.0, 250.0 ] }
  - { kind: box, name: far_box, material: box_a, center_mm: [ -700.0, 250.0, 2900.0 ], size_mm: [ 400.0, 500.0, 400.0 ], yaw_deg: -20.0 }
  - { kind: box, name: low_box, material: box_b, center_mm: [ 250.0, 50.0, 800.0 ], size_mm: [ 150.0, 100.0, 200.0 ], yaw_deg: 10.0 }
