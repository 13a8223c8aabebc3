%YAML:1.0
---
# Family: seed 004's laser scanner in a pipe-like tunnel (drawn size): one wide-angle camera and four
# fixed red line lasers, four bar obstacles 3-80 mm wide at 60-200 mm, advancing 5 mm per frame.
name: mono_tunnel_family
frames: 4
fps: 1
vars:
  half_width: { uniform: [ 125.0, 150.0 ] }
  ceiling: { uniform: [ 160.0, 190.0 ] }
rig:
  image_width: 640
  image_height: 480
  stereo: 0
  left: { fx: { uniform: [ 190.0, 210.0 ] }, fy: 200.0, cx: 319.5, cy: 239.5, dist: [ { uniform: [ -0.06, 0.0 ] }, 0.001, 0.0, 0.0, 0.0 ] }
  sensor: { noise_sigma: { uniform: [ 0.5, 3.0 ] }, shot_gain: { uniform: [ 0.0, 0.04 ] }, ambient: { uniform: [ 0.2, 0.5 ] }, headlight: { uniform: [ 0.2, 0.4 ] }, exposure: { log_uniform: [ 0.6, 1.0 ] }, vignetting: { uniform: [ 0.0, 0.4 ] }, gamma: { uniform: [ 1.0, 2.2 ] }, defocus_px: { choice: [ 0.0, { uniform: [ 0.3, 1.0 ] } ], weights: [ 1.0, 1.0 ] }, jpeg_quality: { choice: [ 100, { int: [ 70, 95 ] } ], weights: [ 1.0, 2.0 ] } }
  mount_height_mm: 86.5
  mount_pitch_deg: 0.0
rig_pose: { position_mm: [ 0.0, 86.5, 0.0 ], velocity_mm_s: [ 0.0, 0.0, 5.0 ] }
materials:
  - { name: floor, type: texture, albedo: { uniform: [ 0.25, 0.6 ] }, contrast: { uniform: [ 0.2, 0.6 ] }, scale_mm: { log_uniform: [ 10.0, 60.0 ] }, octaves: 4, seed: { int: [ 1, 99999 ] } }
  - { name: tunnel, type: texture, albedo: { uniform: [ 0.3, 0.7 ] }, contrast: { uniform: [ 0.1, 0.5 ] }, scale_mm: { log_uniform: [ 20.0, 100.0 ] }, octaves: 4, seed: { int: [ 1, 99999 ] } }
  - { name: metal, type: { choice: [ plain, texture ] }, specular: { choice: [ 0.0, { uniform: [ 0.1, 0.7 ] } ] }, shininess: { log_uniform: [ 10.0, 100.0 ] }, albedo: { uniform: [ 0.4, 0.9 ] }, contrast: 0.3, scale_mm: 10.0, seed: { int: [ 1, 99999 ] } }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: quad, name: ceiling, material: tunnel, center_mm: [ 0.0, { var: ceiling }, 1000.0 ], size_mm: [ 400.0, 3000.0 ], pitch_deg: 90.0 }
  - { kind: wall, name: wall_left, material: tunnel, from_mm: [ { var: half_width, scale: -1.0 }, -500.0 ], to_mm: [ { var: half_width, scale: -1.0 }, 2500.0 ], height_mm: { var: ceiling } }
  - { kind: wall, name: wall_right, material: tunnel, from_mm: [ { var: half_width }, -500.0 ], to_mm: [ { var: half_width }, 2500.0 ], height_mm: { var: ceiling } }
  - { kind: wall, name: end, material: tunnel, from_mm: [ -200.0, 2500.0 ], to_mm: [ 200.0, 2500.0 ], height_mm: 200.0 }
  - repeat: 4
    item: { kind: box, name: obstacle, material: metal, on_floor: 1, center_mm: [ { uniform: [ -90.0, 90.0 ] }, 0.0, { uniform: [ 80.0, 200.0 ] } ], size_mm: [ { log_uniform: [ 3.0, 80.0 ] }, { uniform: [ 30.0, 60.0 ] }, { uniform: [ 10.0, 30.0 ] } ] }
lasers:
  - { name: top, origin_mm: [ 0.0, -24.43, 0.0 ], roll_deg: 0.0, tilt_deg: 40.5, half_angle_deg: 65.0, color: red, sigma_mm: { uniform: [ 0.4, 0.8 ] }, power: { uniform: [ 120.0, 200.0 ] }, ref_mm: 130.0, fixed: 1 }
  - { name: bottom, origin_mm: [ 0.0, 24.43, 0.0 ], roll_deg: 0.0, tilt_deg: -40.5, half_angle_deg: 65.0, color: red, sigma_mm: { uniform: [ 0.4, 0.8 ] }, power: { uniform: [ 120.0, 200.0 ] }, ref_mm: 130.0, fixed: 1 }
  - { name: left, origin_mm: [ -24.43, 0.0, 0.0 ], roll_deg: 90.0, pan_deg: -40.5, half_angle_deg: 65.0, color: red, sigma_mm: { uniform: [ 0.4, 0.8 ] }, power: { uniform: [ 120.0, 200.0 ] }, ref_mm: 130.0, fixed: 1 }
  - { name: right, origin_mm: [ 24.43, 0.0, 0.0 ], roll_deg: 90.0, pan_deg: 40.5, half_angle_deg: 65.0, color: red, sigma_mm: { uniform: [ 0.4, 0.8 ] }, power: { uniform: [ 120.0, 200.0 ] }, ref_mm: 130.0, fixed: 1 }
draw: { separate: { kinds: [ box ], gap_mm: 15.0 } }
