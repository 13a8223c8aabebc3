%YAML:1.0
---
# A straight corridor for the heading estimator (issue #10): textured floor, walls and ceiling
# (a horizontal quad) 2 m wide and 2.5 m high, dark baseboards, dado rails and a ceiling light strip
# along it, floor tile joints (0.5 m x 1 m tiles), an end wall 25 m ahead. One camera 300 mm over
# the floor, pitched 3 deg down, turning 5 deg per frame: frame i has yaw -20 + 5 i deg (right +), so
# the 9 frames cover -20..+20 deg and the truth heading (corridor end right +) is 20 - 5 i deg.
name: corridor
frames: 9
fps: 30
rig:
  image_width: 640
  image_height: 480
  stereo: 0
  left: { fx: 700.0, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ 0.0, 0.0, 0.0, 0.0, 0.0 ] }
  sensor: { noise_sigma: 1.0, shot_gain: 0.02, ambient: 0.55, headlight: 0.35 }
  mount_height_mm: 300.0
  mount_pitch_deg: 3.0
rig_pose: { position_mm: [ 0.0, 300.0, 0.0 ], yaw_deg: -20.0, pitch_deg: 3.0, yaw_rate_deg_s: 150.0 }
materials:
  - { name: floor, type: texture, albedo: 0.45, contrast: 0.4, scale_mm: 80.0, octaves: 5 }
  - { name: grout, type: plain, albedo: 0.12 }
  - { name: wall, type: texture, albedo: 0.7, contrast: 0.3, scale_mm: 200.0, octaves: 6, color: [ 1.0, 0.97, 0.9 ] }
  - { name: ceiling, type: texture, albedo: 0.85, contrast: 0.2, scale_mm: 300.0, octaves: 4 }
  - { name: baseboard, type: texture, albedo: 0.15, contrast: 0.2, scale_mm: 40.0, octaves: 3 }
  - { name: light, type: plain, albedo: 0.98 }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: wall, name: wall_left, material: wall, from_mm: [ -1000.0, -1000.0 ], to_mm: [ -1000.0, 25000.0 ], height_mm: 2500.0 }
  - { kind: wall, name: wall_right, material: wall, from_mm: [ 1000.0, -1000.0 ], to_mm: [ 1000.0, 25000.0 ], height_mm: 2500.0 }
  - { kind: wall, name: wall_end, material: wall, from_mm: [ -1000.0, 25000.0 ], to_mm: [ 1000.0, 25000.0 ], height_mm: 2500.0 }
  - { kind: quad, name: ceiling, material: ceiling, center_mm: [ 0.0, 2500.0, 12000.0 ], size_mm: [ 2000.0, 26000.0 ], pitch_deg: 90.0 }
  - { kind: box, name: baseboard_left, material: baseboard, center_mm: [ -990.0, 60.0, 12000.0 ], size_mm: [ 20.0, 120.0, 26000.0 ] }
  - { kind: box, name: baseboard_right, material: baseboard, center_mm: [ 990.0, 60.0, 12000.0 ], size_mm: [ 20.0, 120.0, 26000.0 ] }
  - { kind: box, name: rail_left, material: baseboard, center_mm: [ -990.0, 900.0, 12000.0 ], size_mm: [ 20.0, 60.0, 26000.0 ] }
  - { kind: box, name: rail_right, material: baseboard, center_mm: [ 990.0, 900.0, 12000.0 ], size_mm: [ 20.0, 60.0, 26000.0 ] }
  - { kind: quad, name: light_strip, material: light, center_mm: [ 0.0, 2490.0, 12500.0 ], size_mm: [ 250.0, 24000.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_x-500, material: grout, center_mm: [ -500.0, 1.0, 12000.0 ], size_mm: [ 15.0, 26000.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_x0, material: grout, center_mm: [ 0.0, 1.0, 12000.0 ], size_mm: [ 15.0, 26000.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_x500, material: grout, center_mm: [ 500.0, 1.0, 12000.0 ], size_mm: [ 15.0, 26000.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z1000, material: grout, center_mm: [ 0.0, 1.0, 1000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z2000, material: grout, center_mm: [ 0.0, 1.0, 2000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z3000, material: grout, center_mm: [ 0.0, 1.0, 3000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z4000, material: grout, center_mm: [ 0.0, 1.0, 4000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z5000, material: grout, center_mm: [ 0.0, 1.0, 5000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z6000, material: grout, center_mm: [ 0.0, 1.0, 6000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z7000, material: grout, center_mm: [ 0.0, 1.0, 7000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z8000, material: grout, center_mm: [ 0.0, 1.0, 8000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z9000, material: grout, center_mm: [ 0.0, 1.0, 9000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z10000, material: grout, center_mm: [ 0.0, 1.0, 10000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z11000, material: grout, center_mm: [ 0.0, 1.0, 11000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z12000, material: grout, center_mm: [ 0.0, 1.0, 12000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z13000, material: grout, center_mm: [ 0.0, 1.0, 13000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z14000, material: grout, center_mm: [ 0.0, 1.0, 14000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z15000, material: grout, center_mm: [ 0.0, 1.0, 15000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z16000, material: grout, center_mm: [ 0.0, 1.0, 16000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z17000, material: grout, center_mm: [ 0.0, 1.0, 17000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z18000, material: grout, center_mm: [ 0.0, 1.0, 18000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z19000, material: grout, center_mm: [ 0.0, 1.0, 19000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z20000, material: grout, center_mm: [ 0.0, 1.0, 20000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z21000, material: grout, center_mm: [ 0.0, 1.0, 21000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z22000, material: grout, center_mm: [ 0.0, 1.0, 22000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z23000, material: grout, center_mm: [ 0.0, 1.0, 23000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
  - { kind: quad, name: joint_z24000, material: grout, center_mm: [ 0.0, 1.0, 24000.0 ], size_mm: [ 2000.0, 15.0 ], pitch_deg: 90.0 }
