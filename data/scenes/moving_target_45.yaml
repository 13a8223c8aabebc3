%YAML:1.0
---
# The moving_target box at 170 mm/s, 45 deg between its motion and the optical axis (crossing from
# the right). Over the 150 frames (30 fps) the box stays wholly in view: centre X 600 -> -1 mm,
# Z 2650 -> 2049 mm (front face from 2.5 m).
name: moving_target_45
frames: 150
fps: 30
rig:
  image_width: 640
  image_height: 480
  left: { fx: 700.0, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ -0.03, 0.01, 0.0, 0.0, 0.0 ] }
  baseline_mm: 120.0
  sensor: { noise_sigma: 1.0, shot_gain: 0.02, ambient: 0.55, headlight: 0.35 }
  mount_height_mm: 300.0
  mount_pitch_deg: 3.0
materials:
  - { name: floor, type: texture, albedo: 0.45, contrast: 0.5, scale_mm: 60.0, octaves: 5 }
  - { name: wall, type: texture, albedo: 0.6, contrast: 0.4, scale_mm: 150.0, octaves: 6 }
  - { name: target, type: texture, albedo: 0.55, contrast: 0.6, scale_mm: 40.0, octaves: 4, color: [ 1.0, 0.75, 0.55 ] }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: wall, name: back_wall, material: wall, from_mm: [ -4000.0, 6000.0 ], to_mm: [ 4000.0, 6000.0 ], height_mm: 3000.0 }
  - { kind: box, name: target, material: target, center_mm: [ 600.0, 200.0, 2650.0 ], size_mm: [ 300.0, 400.0, 300.0 ], velocity_mm_s: [ -120.2, 0.0, -120.2 ] }
