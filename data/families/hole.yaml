%YAML:1.0
---
# Family: a rectangular hole (300-1200 x 300-1000 mm, 100-500 mm deep) in a textured floor, its
# near edge 0.8-3 m ahead and off-axis by up to 500 mm, in front of a back wall.
name: hole_family
frames: 1
rig:
  image_width: 640
  image_height: 480
  left: { fx: { uniform: [ 600.0, 800.0 ] }, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ { uniform: [ -0.3, 0.0 ] }, { uniform: [ 0.0, 0.1 ] }, 0.0, 0.0, 0.0 ] }
  baseline_mm: { uniform: [ 80.0, 160.0 ] }
  sensor: { noise_sigma: { uniform: [ 0.5, 4.0 ] }, shot_gain: { uniform: [ 0.0, 0.05 ] }, ambient: { uniform: [ 0.3, 0.8 ] }, headlight: { uniform: [ 0.1, 0.5 ] }, exposure: { log_uniform: [ 0.6, 1.5 ] }, vignetting: { uniform: [ 0.0, 0.5 ] }, gamma: { uniform: [ 1.0, 2.2 ] }, defocus_px: { choice: [ 0.0, { uniform: [ 0.3, 1.5 ] } ], weights: [ 1.0, 1.0 ] }, motion_blur_px: { choice: [ 0.0, { uniform: [ 0.5, 3.0 ] } ], weights: [ 2.0, 1.0 ] }, motion_blur_deg: { uniform: [ 0.0, 180.0 ] }, jpeg_quality: { choice: [ 100, { int: [ 60, 95 ] } ], weights: [ 1.0, 2.0 ] } }
  mount_height_mm: { uniform: [ 250.0, 450.0 ] }
  mount_pitch_deg: { uniform: [ 8.0, 16.0 ] }
materials:
  - { name: floor, type: { choice: [ texture, texture, carpet, dots ] }, grain_mm: { uniform: [ 2.0, 8.0 ] }, density: { uniform: [ 0.05, 0.5 ] }, radius_mm: { uniform: [ 2.0, 6.0 ] }, specular: { choice: [ 0.0, { uniform: [ 0.05, 0.4 ] } ] }, shininess: { log_uniform: [ 5.0, 60.0 ] }, albedo: { uniform: [ 0.2, 0.8 ] }, contrast: { uniform: [ 0.3, 0.7 ] }, scale_mm: { log_uniform: [ 15.0, 120.0 ] }, octaves: { int: [ 3, 6 ] }, seed: { int: [ 1, 99999 ] } }
  - { name: pit, type: texture, albedo: { uniform: [ 0.1, 0.6 ] }, contrast: { uniform: [ 0.3, 0.7 ] }, scale_mm: { log_uniform: [ 15.0, 80.0 ] }, octaves: 4, seed: { int: [ 1, 99999 ] } }
  - { name: wall, type: texture, albedo: { uniform: [ 0.3, 0.8 ] }, contrast: 0.4, scale_mm: 150.0, octaves: 6, seed: { int: [ 1, 99999 ] } }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: hole, name: hole, material: pit, center_mm: [ { uniform: [ -500.0, 500.0 ] }, { uniform: [ 1300.0, 3300.0 ] } ], size_mm: [ { uniform: [ 300.0, 1200.0 ] }, { uniform: [ 300.0, 1000.0 ] } ], depth_mm: { uniform: [ 100.0, 500.0 ] } }
  - { kind: wall, name: back_wall, material: wall, from_mm: [ -4000.0, 5500.0 ], to_mm: [ 4000.0, 5500.0 ], height_mm: 2500.0 }
