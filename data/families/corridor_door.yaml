%YAML:1.0
---
# Family: a corridor 1.3-2 m wide with a door frame (opening 700-1000 mm, jambs 10-40 mm thick and
# 30-80 mm wide, a 0-50 mm doorstep, open or closed, yawed up to +-20 deg) 1.0-1.6 m ahead of a
# stereo pair whose pose (offset, yaw) is drawn, with the two servo-steered red line lasers of seed
# 000 patrolling over the frames (laser-off frames too).
name: corridor_door_family
frames: 8
fps: 10
vars:
  half_width: { uniform: [ 650.0, 1000.0 ] }
  door_z: { uniform: [ 1000.0, 1600.0 ] }
rig:
  image_width: 640
  image_height: 480
  left: { fx: { uniform: [ 640.0, 760.0 ] }, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ { uniform: [ -0.3, 0.0 ] }, { uniform: [ 0.0, 0.1 ] }, 0.0, 0.0, 0.0 ] }
  right: { fx: 702.0, fy: 701.0, cx: 321.0, cy: 238.0, dist: [ { uniform: [ -0.3, 0.0 ] }, { uniform: [ 0.0, 0.1 ] }, 0.0, 0.0, 0.0 ] }
  baseline_mm: { uniform: [ 100.0, 140.0 ] }
  right_rotation_deg: [ { uniform: [ -0.3, 0.3 ] }, { uniform: [ -0.3, 0.3 ] }, { uniform: [ -0.3, 0.3 ] } ]
  sensor: { noise_sigma: { uniform: [ 0.5, 3.0 ] }, shot_gain: { uniform: [ 0.0, 0.04 ] }, ambient: { uniform: [ 0.3, 0.7 ] }, headlight: { uniform: [ 0.2, 0.45 ] }, exposure: { log_uniform: [ 0.8, 1.2 ] }, vignetting: { uniform: [ 0.0, 0.4 ] }, gamma: { uniform: [ 1.0, 2.2 ] }, defocus_px: { choice: [ 0.0, { uniform: [ 0.3, 1.0 ] } ], weights: [ 1.0, 1.0 ] }, jpeg_quality: { choice: [ 100, { int: [ 70, 95 ] } ], weights: [ 1.0, 2.0 ] } }
  mount_height_mm: 300.0
  mount_pitch_deg: 8.0
rig_pose: { position_mm: [ { uniform: [ -150.0, 150.0 ] }, 300.0, { uniform: [ -200.0, 100.0 ] } ], yaw_deg: { uniform: [ -5.0, 5.0 ] }, pitch_deg: { uniform: [ 6.0, 10.0 ] } }
materials:
  - { name: floor, type: { choice: [ texture, texture, carpet ] }, grain_mm: { uniform: [ 2.0, 6.0 ] }, specular: { choice: [ 0.0, { uniform: [ 0.05, 0.4 ] } ] }, shininess: { log_uniform: [ 5.0, 60.0 ] }, albedo: { uniform: [ 0.2, 0.7 ] }, contrast: { uniform: [ 0.3, 0.6 ] }, scale_mm: { log_uniform: [ 15.0, 100.0 ] }, octaves: { int: [ 3, 6 ] }, seed: { int: [ 1, 99999 ] } }
  - { name: wall, type: { choice: [ texture, texture, plain ] }, albedo: { uniform: [ 0.3, 0.85 ] }, contrast: { uniform: [ 0.1, 0.5 ] }, scale_mm: { log_uniform: [ 30.0, 250.0 ] }, octaves: { int: [ 3, 6 ] }, seed: { int: [ 1, 99999 ] } }
  - { name: frame, type: { choice: [ texture, texture, plain ] }, specular: { choice: [ 0.0, { uniform: [ 0.05, 0.4 ] } ] }, shininess: { log_uniform: [ 5.0, 60.0 ] }, albedo: { uniform: [ 0.3, 0.85 ] }, contrast: { uniform: [ 0.1, 0.4 ] }, scale_mm: { log_uniform: [ 10.0, 60.0 ] }, octaves: 4, seed: { int: [ 1, 99999 ] } }
  - { name: step, type: texture, albedo: { uniform: [ 0.2, 0.6 ] }, contrast: { uniform: [ 0.2, 0.5 ] }, scale_mm: 20.0, octaves: 3, seed: { int: [ 1, 99999 ] } }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: wall, name: wall_left, material: wall, from_mm: [ { var: half_width, scale: -1.0 }, -500.0 ], to_mm: [ { var: half_width, scale: -1.0 }, 6000.0 ], height_mm: 2200.0 }
  - { kind: wall, name: wall_right, material: wall, from_mm: [ { var: half_width }, -500.0 ], to_mm: [ { var: half_width }, 6000.0 ], height_mm: 2200.0 }
  - { kind: wall, name: wall_end, material: wall, from_mm: [ -1200.0, { var: door_z, offset: 2500.0 } ], to_mm: [ 1200.0, { var: door_z, offset: 2500.0 } ], height_mm: 2200.0 }
  - kind: door
    name: door
    material: frame
    wall_material: wall
    step_material: step
    center_mm: [ { uniform: [ -80.0, 80.0 ] }, { var: door_z } ]
    opening_mm: { uniform: [ 700.0, 1000.0 ] }
    jamb_thickness_mm: [ { uniform: [ 10.0, 40.0 ] }, { uniform: [ 10.0, 40.0 ] } ]
    jamb_width_mm: { uniform: [ 30.0, 80.0 ] }
    height_mm: 2000.0
    lintel_mm: 60.0
    wall_width_mm: 800.0
    step_height_mm: { choice: [ 0.0, { uniform: [ 5.0, 50.0 ] } ], weights: [ 1.0, 3.0 ] }
    step_depth_mm: { uniform: [ 40.0, 100.0 ] }
    open: { choice: [ 1, 0 ], weights: [ 3.0, 1.0 ] }
    yaw_deg: { uniform: [ -20.0, 20.0 ] }
lasers:
  - { name: horizontal, origin_mm: [ 60.0, -30.0, 0.0 ], roll_deg: 0.0, pan_deg: -3.0, tilt_deg: 1.5, half_angle_deg: 35.0, color: red, sigma_mm: { uniform: [ 1.0, 3.0 ] }, power: { uniform: [ 150.0, 300.0 ] }, ref_mm: 1000.0, sweep: { pan_deg: [ -3.0, -3.0 ], tilt_deg: [ -2.0, 9.0 ], period_frames: 8 } }
  - { name: vertical, origin_mm: [ 60.0, -30.0, 0.0 ], roll_deg: 90.0, pan_deg: -3.0, tilt_deg: 1.5, half_angle_deg: 35.0, color: red, sigma_mm: { uniform: [ 1.0, 3.0 ] }, power: { uniform: [ 150.0, 300.0 ] }, ref_mm: 1000.0, sweep: { pan_deg: [ -22.0, 18.0 ], tilt_deg: [ 1.5, 1.5 ], period_frames: 8 } }
