%YAML:1.0
---
# Family: a straight corridor 1.6-3 m wide and 2.3-3 m high (textured floor, walls and ceiling,
# baseboards, a ceiling light strip, floor tile joints every metre) seen by one camera whose
# start yaw (+-25 deg), turn rate, pitch, position and lens distortion are drawn, for binocle-heading.
# Truth heading per frame: from frames.jsonl rig_pose_world (the corridor axis is world +Z).
name: corridor_heading_family
frames: 5
fps: 30
vars:
  half_width: { uniform: [ 800.0, 1500.0 ] }
  height: { uniform: [ 2300.0, 3000.0 ] }
rig:
  image_width: 640
  image_height: 480
  stereo: 0
  left: { fx: { uniform: [ 450.0, 800.0 ] }, fy: 700.0, cx: { uniform: [ 310.0, 330.0 ] }, cy: { uniform: [ 230.0, 250.0 ] }, dist: [ { uniform: [ -0.35, 0.0 ] }, { uniform: [ 0.0, 0.12 ] }, 0.0, 0.0, 0.0 ] }
  sensor: { noise_sigma: { uniform: [ 0.5, 4.0 ] }, shot_gain: { uniform: [ 0.0, 0.05 ] }, ambient: { uniform: [ 0.3, 0.8 ] }, headlight: { uniform: [ 0.1, 0.5 ] }, exposure: { log_uniform: [ 0.6, 1.5 ] }, vignetting: { uniform: [ 0.0, 0.5 ] }, gamma: { uniform: [ 1.0, 2.2 ] }, defocus_px: { choice: [ 0.0, { uniform: [ 0.3, 1.5 ] } ], weights: [ 1.0, 1.0 ] }, motion_blur_px: { choice: [ 0.0, { uniform: [ 0.5, 3.0 ] } ], weights: [ 2.0, 1.0 ] }, motion_blur_deg: { uniform: [ 0.0, 180.0 ] }, jpeg_quality: { choice: [ 100, { int: [ 60, 95 ] } ], weights: [ 1.0, 2.0 ] } }
  mount_height_mm: 300.0
  mount_pitch_deg: 3.0
render: { supersample: 2 }
rig_pose: { position_mm: [ { uniform: [ -400.0, 400.0 ] }, { uniform: [ 200.0, 1200.0 ] }, 0.0 ], yaw_deg: { uniform: [ -25.0, 25.0 ] }, pitch_deg: { uniform: [ -5.0, 10.0 ] }, roll_deg: { uniform: [ -3.0, 3.0 ] }, yaw_rate_deg_s: { uniform: [ -60.0, 60.0 ] } }
materials:
  - { name: floor, type: { choice: [ texture, texture, plain ] }, albedo: { uniform: [ 0.2, 0.7 ] }, contrast: { uniform: [ 0.2, 0.6 ] }, scale_mm: { log_uniform: [ 20.0, 200.0 ] }, octaves: 5, seed: { int: [ 1, 99999 ] } }
  - { name: grout, type: plain, albedo: { uniform: [ 0.05, 0.2 ] } }
  - { name: wall, type: { choice: [ texture, texture, plain ] }, albedo: { uniform: [ 0.4, 0.9 ] }, contrast: { uniform: [ 0.1, 0.4 ] }, scale_mm: { log_uniform: [ 50.0, 400.0 ] }, octaves: 6, color: [ 1.0, 0.97, 0.9 ], seed: { int: [ 1, 99999 ] } }
  - { name: ceiling, type: texture, albedo: { uniform: [ 0.5, 0.95 ] }, contrast: { uniform: [ 0.1, 0.3 ] }, scale_mm: 300.0, octaves: 4, seed: { int: [ 1, 99999 ] } }
  - { name: baseboard, type: texture, albedo: { uniform: [ 0.05, 0.3 ] }, contrast: 0.2, scale_mm: 40.0, octaves: 3 }
  - { name: light, type: plain, albedo: 0.98 }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: wall, name: wall_left, material: wall, from_mm: [ { var: half_width, scale: -1.0 }, -1000.0 ], to_mm: [ { var: half_width, scale: -1.0 }, 30000.0 ], height_mm: { var: height } }
  - { kind: wall, name: wall_right, material: wall, from_mm: [ { var: half_width }, -1000.0 ], to_mm: [ { var: half_width }, 30000.0 ], height_mm: { var: height } }
  - { kind: wall, name: wall_end, material: wall, from_mm: [ -3000.0, 30000.0 ], to_mm: [ 3000.0, 30000.0 ], height_mm: 3000.0 }
  - { kind: quad, name: ceiling, material: ceiling, center_mm: [ 0.0, { var: height }, 14500.0 ], size_mm: [ 3000.0, 31000.0 ], pitch_deg: 90.0 }
  - { kind: box, name: baseboard_left, material: baseboard, center_mm: [ { var: half_width, scale: -1.0, offset: 10.0 }, 60.0, 14500.0 ], size_mm: [ 20.0, 120.0, 31000.0 ] }
  - { kind: box, name: baseboard_right, material: baseboard, center_mm: [ { var: half_width, offset: -10.0 }, 60.0, 14500.0 ], size_mm: [ 20.0, 120.0, 31000.0 ] }
  - { kind: quad, name: light_strip, material: light, center_mm: [ 0.0, { var: height, offset: -10.0 }, 15000.0 ], size_mm: [ { uniform: [ 150.0, 400.0 ] }, 29000.0 ], pitch_deg: 90.0 }
  - repeat: 25
    item: { kind: quad, name: joint, material: grout, center_mm: [ 0.0, 1.0, { sequence: [ 1000.0, 1000.0 ] } ], size_mm: [ 3000.0, 15.0 ], pitch_deg: 90.0 }
