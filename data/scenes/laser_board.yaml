%YAML:1.0
---
# Laser-plane calibration set: the chessboard of chessboard_stereo at 12 random poses with one fixed
# red line laser falling across it (its plane is in rig.yaml laser_planes); lasers-off images too.
name: laser_board
frames: 12
fps: 1
seed: 5
rig:
  image_width: 640
  image_height: 480
  left: { fx: 700.0, fy: 702.0, cx: 322.0, cy: 241.0, dist: [ -0.2, 0.05, 0.001, -0.0005, 0.0 ] }
  right: { fx: 705.0, fy: 706.0, cx: 317.0, cy: 236.5, dist: [ -0.19, 0.045, -0.0008, 0.0006, 0.0 ] }
  baseline_mm: 120.0
  right_rotation_deg: [ 0.5, -1.0, 0.3 ]
  sensor: { noise_sigma: 1.0, shot_gain: 0.02, ambient: 0.6, headlight: 0.3 }
rig_pose: { position_mm: [ 0.0, 1000.0, 0.0 ] }
materials:
  - { name: backdrop, type: texture, albedo: 0.45, contrast: 0.3, scale_mm: 200.0, octaves: 3 }
objects:
  - { kind: wall, name: backdrop, material: backdrop, from_mm: [ -4000.0, 3000.0 ], to_mm: [ 4000.0, 3000.0 ], bottom_mm: -2000.0, height_mm: 5000.0 }
  - kind: chessboard
    name: board
    cols: 9
    rows: 6
    square_mm: 25.0
    border_mm: 20.0
    random: { distance_mm: [ 450.0, 900.0 ], tilt_max_deg: 35.0, roll_max_deg: 15.0, margin_px: 15.0 }
lasers:
  - { name: line, origin_mm: [ 60.0, -40.0, 0.0 ], roll_deg: 0.0, pan_deg: -3.0, tilt_deg: 3.0, half_angle_deg: 40.0, color: red, sigma_mm: 1.5, power: 160.0, fixed: 1 }
