%YAML:1.0
---
# Seed 004's laser scanner: one wide-angle camera (116 deg) and four fixed red line lasers 24.43 mm off
# the optical axis, tilted/panned 40.5 deg so that each line meets its tunnel face (floor, ceiling,
# walls) 130 mm ahead; obstacles 5/10/30/50 mm wide at 80-130 mm. The robot advances 5 mm per frame
# (as the paper's 5 mm increments). The four planes are rig.yaml laser_planes.
name: mono_laser
frames: 10
fps: 1
rig:
  image_width: 640
  image_height: 480
  stereo: 0
  left: { fx: 200.0, fy: 200.0, cx: 319.5, cy: 239.5, dist: [ -0.03, 0.001, 0.0, 0.0, 0.0 ] }
  sensor: { noise_sigma: 1.5, shot_gain: 0.03, ambient: 0.35, headlight: 0.3, exposure: 0.8 }
  mount_height_mm: 86.5
  mount_pitch_deg: 0.0
rig_pose: { position_mm: [ 0.0, 86.5, 0.0 ], velocity_mm_s: [ 0.0, 0.0, 5.0 ] }
materials:
  - { name: floor, type: texture, albedo: 0.4, contrast: 0.4, scale_mm: 40.0, octaves: 4 }
  - { name: tunnel, type: texture, albedo: 0.5, contrast: 0.3, scale_mm: 60.0, octaves: 4 }
  - { name: metal, type: plain, albedo: 0.7 }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: quad, name: ceiling, material: tunnel, center_mm: [ 0.0, 173.0, 1000.0 ], size_mm: [ 271.0, 3000.0 ], pitch_deg: 90.0 }
  - { kind: wall, name: wall_left, material: tunnel, from_mm: [ -135.4, -500.0 ], to_mm: [ -135.4, 2500.0 ], height_mm: 173.0 }
  - { kind: wall, name: wall_right, material: tunnel, from_mm: [ 135.4, -500.0 ], to_mm: [ 135.4, 2500.0 ], height_mm: 173.0 }
  - { kind: wall, name: end, material: tunnel, from_mm: [ -135.4, 2500.0 ], to_mm: [ 135.4, 2500.0 ], height_mm: 173.0 }
  - { kind: box, name: obstacle_5mm, material: metal, center_mm: [ -60.0, 25.0, 90.0 ], size_mm: [ 5.0, 50.0, 20.0 ] }
  - { kind: box, name: obstacle_10mm, material: metal, center_mm: [ -20.0, 25.0, 105.0 ], size_mm: [ 10.0, 50.0, 20.0 ] }
  - { kind: box, name: obstacle_30mm, material: metal, center_mm: [ 25.0, 25.0, 120.0 ], size_mm: [ 30.0, 50.0, 20.0 ] }
  - { kind: box, name: obstacle_50mm, material: metal, center_mm: [ 85.0, 25.0, 135.0 ], size_mm: [ 50.0, 50.0, 20.0 ] }
lasers:
  - { name: top, origin_mm: [ 0.0, -24.43, 0.0 ], roll_deg: 0.0, tilt_deg: 40.5, half_angle_deg: 65.0, color: red, sigma_mm: 0.6, power: 160.0, ref_mm: 130.0, fixed: 1 }
  - { name: bottom, origin_mm: [ 0.0, 24.43, 0.0 ], roll_deg: 0.0, tilt_deg: -40.5, half_angle_deg: 65.0, color: red, sigma_mm: 0.6, power: 160.0, ref_mm: 130.0, fixed: 1 }
  - { name: left, origin_mm: [ -24.43, 0.0, 0.0 ], roll_deg: 90.0, pan_deg: -40.5, half_angle_deg: 65.0, color: red, sigma_mm: 0.6, power: 160.0, ref_mm: 130.0, fixed: 1 }
  - { name: right, origin_mm: [ 24.43, 0.0, 0.0 ], roll_deg: 90.0, pan_deg: 40.5, half_angle_deg: 65.0, color: red, sigma_mm: 0.6, power: 160.0, ref_mm: 130.0, fixed: 1 }
