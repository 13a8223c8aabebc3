%YAML:1.0
---
# Stereo calibration set: a 9 x 6 inner-corner chessboard (25 mm squares) at 20 random poses
# (0.4-1.2 m, tilts up to 40 deg, whole board in both views), seen by a rig with non-trivial
# distortion and a slightly rotated right camera. Poses depend on `seed` below, noise on --seed.
name: chessboard_stereo
frames: 20
fps: 1
seed: 11
# 4 x 4 samples per pixel: OpenCV's corners then match the truth to < 0.1 px RMS in every frame.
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
  - kind: chessboard
    name: board
    cols: 9
    rows: 6
    square_mm: 25.0
    border_mm: 20.0
    random: { distance_mm: [ 400.0, 1200.0 ], tilt_max_deg: 40.0, roll_max_deg: 20.0, margin_px: 15.0, center_range: [ 0.1, 0.9 ] }
