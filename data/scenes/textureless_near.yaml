%YAML:1.0
---
# A blank wall and a blank floor where passive stereo fails, with the two red lasers of corridor_door
# (fixed here) drawing a cross near the image centre.
# Variant textureless_near: the blank wall stands 0.5 m ahead (issue 5's stereo accuracy range).
name: textureless_near
frames: 2
rig:
  image_width: 640
  image_height: 480
  left: { fx: 700.0, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ -0.05, 0.02, 0.0, 0.0, 0.0 ] }
  baseline_mm: 120.0
  sensor: { noise_sigma: 1.0, shot_gain: 0.02, ambient: 0.5, headlight: 0.3 }
  mount_height_mm: 300.0
  mount_pitch_deg: 5.0
materials:
  - { name: blank_floor, type: plain, albedo: 0.55 }
  - { name: blank_wall, type: plain, albedo: 0.7 }
objects:
  - { kind: floor, name: floor, material: blank_floor }
  - { kind: wall, name: wall, material: blank_wall, from_mm: [ -3000.0, 500.0 ], to_mm: [ 3000.0, 500.0 ], height_mm: 2500.0 }
lasers:
  - { name: horizontal, origin_mm: [ 60.0, -30.0, 0.0 ], roll_deg: 0.0, pan_deg: -2.3, tilt_deg: 1.1, half_angle_deg: 35.0, color: red, sigma_mm: 2.0, power: 200.0, fixed: 1 }
  - { name: vertical, origin_mm: [ 60.0, -30.0, 0.0 ], roll_deg: 90.0, pan_deg: -2.3, tilt_deg: 1.1, half_angle_deg: 35.0, color: red, sigma_mm: 2.0, power: 200.0, fixed: 1 }
