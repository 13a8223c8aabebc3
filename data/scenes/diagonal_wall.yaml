%YAML:1.0
---
# A plain wall 1.2 m ahead lit by three fixed red line lasers: horizontal, vertical and diagonal
# (rolled 45 deg), for stereo matching of stripes at any angle (issue 21). Laser-off frames too.
name: diagonal_wall
frames: 2
rig:
  image_width: 640
  image_height: 480
  left: { fx: 700.0, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ -0.05, 0.02, 0.0, 0.0, 0.0 ] }
  baseline_mm: 120.0
  sensor: { noise_sigma: 1.0, shot_gain: 0.02, ambient: 0.5, headlight: 0.3 }
materials:
  - { name: blank_wall, type: plain, albedo: 0.7 }
objects:
  - { kind: wall, name: wall, material: blank_wall, from_mm: [ -3000.0, 1200.0 ], to_mm: [ 3000.0, 1200.0 ], bottom_mm: -1500.0, height_mm: 3000.0 }
lasers:
  - { name: horizontal, origin_mm: [ 60.0, -30.0, 0.0 ], roll_deg: 0.0, pan_deg: -2.3, tilt_deg: 3.0, half_angle_deg: 30.0, color: red, sigma_mm: 2.0, power: 200.0, fixed: 1 }
  - { name: vertical, origin_mm: [ 60.0, -30.0, 0.0 ], roll_deg: 90.0, pan_deg: -6.0, tilt_deg: 1.1, half_angle_deg: 25.0, color: red, sigma_mm: 2.0, power: 200.0, fixed: 1 }
  - { name: diagonal, origin_mm: [ 60.0, -30.0, 0.0 ], roll_deg: 45.0, pan_deg: 4.0, tilt_deg: 1.1, half_angle_deg: 25.0, color: red, sigma_mm: 2.0, power: 200.0, fixed: 1 }
