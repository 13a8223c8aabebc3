%YAML:1.0
---
# Family: one textured box 1.5-4 m ahead moving at a drawn constant velocity (up to 300 mm/s across,
# 0-250 mm/s toward the camera) in front of a back wall, 30 frames at 30 fps, for binocle-track.
name: moving_family
frames: 30
fps: 30
rig:
  image_width: 640
  image_height: 480
  left: { fx: { uniform: [ 600.0, 800.0 ] }, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ { uniform: [ -0.3, 0.0 ] }, { uniform: [ 0.0, 0.1 ] }, 0.0, 0.0, 0.0 ] }
  baseline_mm: { uniform: [ 80.0, 160.0 ] }
  sensor: { noise_sigma: { uniform: [ 0.5, 3.0 ] }, shot_gain: { uniform: [ 0.0, 0.04 ] }, ambient: { uniform: [ 0.35, 0.7 ] }, headlight: { uniform: [ 0.2, 0.45 ] }, exposure: { log_uniform: [ 0.8, 1.2 ] }, vignetting: { uniform: [ 0.0, 0.5 ] }, gamma: { uniform: [ 1.0, 2.2 ] }, defocus_px: { choice: [ 0.0, { uniform: [ 0.3, 1.5 ] } ], weights: [ 1.0, 1.0 ] }, motion_blur_px: { choice: [ 0.0, { uniform: [ 0.5, 3.0 ] } ], weights: [ 2.0, 1.0 ] }, motion_blur_deg: { uniform: [ 0.0, 180.0 ] }, jpeg_quality: { choice: [ 100, { int: [ 60, 95 ] } ], weights: [ 1.0, 2.0 ] } }
  mount_height_mm: 300.0
  mount_pitch_deg: { uniform: [ 0.0, 6.0 ] }
render: { supersample: 2 }
materials:
  - { name: floor, type: texture, albedo: { uniform: [ 0.25, 0.7 ] }, contrast: { uniform: [ 0.3, 0.6 ] }, scale_mm: { log_uniform: [ 20.0, 100.0 ] }, octaves: 5, seed: { int: [ 1, 99999 ] } }
  - { name: wall, type: texture, albedo: { uniform: [ 0.3, 0.8 ] }, contrast: { uniform: [ 0.2, 0.5 ] }, scale_mm: { log_uniform: [ 60.0, 250.0 ] }, octaves: 6, seed: { int: [ 1, 99999 ] } }
  - { name: target, type: texture, albedo: { uniform: [ 0.3, 0.8 ] }, contrast: { uniform: [ 0.4, 0.8 ] }, scale_mm: { log_uniform: [ 15.0, 60.0 ] }, octaves: 4, color: [ 1.0, 0.75, 0.55 ], seed: { int: [ 1, 99999 ] } }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: wall, name: back_wall, material: wall, from_mm: [ -5000.0, 6500.0 ], to_mm: [ 5000.0, 6500.0 ], height_mm: 3000.0 }
  - { kind: box, name: target, material: target, on_floor: 1, center_mm: [ { uniform: [ -600.0, 600.0 ] }, 0.0, { uniform: [ 1500.0, 4000.0 ] } ], size_mm: [ { uniform: [ 200.0, 500.0 ] }, { uniform: [ 250.0, 600.0 ] }, { uniform: [ 200.0, 500.0 ] } ], yaw_deg: { uniform: [ -30.0, 30.0 ] }, velocity_mm_s: [ { uniform: [ -300.0, 300.0 ] }, 0.0, { uniform: [ -250.0, 0.0 ] } ] }
draw: { visible: { kinds: [ box ], min_depth_mm: 800.0 } }
