%YAML:1.0
---
# Stereo calibration set with a ChArUco target: 8 x 6 squares (30 mm, 4x4 markers of 18 mm,
# DICT_4X4_50) at 20 random poses (0.4-0.9 m, tilts up to 40 deg). Every 4th frame (3, 7, ...)
# shows only part of the board (30-85 % of its 35 inner corners in each view), which is what
# ChArUco is for. Same rig as chessboard_stereo.
name: charuco_stereo
frames: 20
fps: 1
seed: 12
render: { supersample: 4 }
rig:
  image_width: 640
  image_height: 480
  distortion_model: plumb_bob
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
  - kind: charuco
    name: board
    squares_x: 8
    squares_y: 6
    square_mm: 30.0
    marker_mm: 18.0
    dict: DICT_4X4_50
    border_mm: 15.0
    random: { distance_mm: [ 400.0, 900.0 ], tilt_max_deg: 40.0, roll_max_deg: 20.0, margin_px: 15.0, center_range: [ 0.1, 0.9 ], partial_every: 4, partial_fraction: [ 0.3, 0.85 ] }
