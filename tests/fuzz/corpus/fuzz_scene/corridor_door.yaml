%YAML:1.0
---
# A corridor with an open door frame (jambs 20 mm thick as seed 000's Table 3) and a 15 mm doorstep,
# seen by a 120 mm stereo pair 300 mm over the floor, with two red servo-steered line lasers between
# the cameras (one near horizontal, one near vertical) patrolling over the frames.
# The door stands 1.1 m ahead so both jambs are inside the 49 deg field of view (f = 700 px).
name: corridor_door
frames: 8
fps: 10
rig:
  image_width: 640
  image_height: 480
  distortion_model: plumb_bob
  left: { fx: 700.0, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ -0.05, 0.02, 0.0, 0.0, 0.0 ] }
  right: { fx: 702.0, fy: 701.0, cx: 321.0, cy: 238.0, dist: [ -0.04, 0.015, 0.0, 0.0, 0.0 ] }
  baseline_mm: 120.0
  right_rotation_deg: [ 0.2, -0.3, 0.1 ]
  sensor: { noise_sigma: 1.0, shot_gain: 0.02, ambient: 0.55, headlight: 0.35, exposure: 1.0 }
  mount_height_mm: 300.0
  mount_pitch_deg: 8.0
materials:
  - { name: floor, type: texture, albedo: 0.45, contrast: 0.5, scale_mm: 60.0, octaves: 5 }
  - { name: wall, type: texture, albedo: 0.6, contrast: 0.35, scale_mm: 120.0, octaves: 5, color: [ 1.0, 0.97, 0.9 ] }
  - { name: frame, type: texture, albedo: 0.7, contrast: 0.25, scale_mm: 30.0, octaves: 4, color: [ 0.95, 0.9, 0.8 ] }
  - { name: step, type: texture, albedo: 0.35, contrast: 0.4, scale_mm: 20.0, octaves: 3 }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: wall, name: wall_left, material: wall, from_mm: [ -700.0, -500.0 ], to_mm: [ -700.0, 5000.0 ], height_mm: 2200.0 }
  - { kind: wall, name: wall_right, material: wall, from_mm: [ 700.0, -500.0 ], to_mm: [ 700.0, 5000.0 ], height_mm: 2200.0 }
  - { kind: wall, name: wall_end, material: wall, from_mm: [ -700.0, 4000.0 ], to_mm: [ 700.0, 4000.0 ], height_mm: 2200.0 }
  - kind: door
    name: door
    material: frame
    wall_material: wall
    step_material: step
    center_mm: [ 0.0, 1100.0 ]
    opening_mm: 800.0
    jamb_thickness_mm: [ 20.0, 20.0 ]
    jamb_width_mm: 40.0
    height_mm: 2000.0
    lintel_mm: 60.0
    wall_width_mm: 220.0
    step_height_mm: 15.0
    step_depth_mm: 60.0
    open: 1
lasers:
  - name: horizontal
    origin_mm: [ 60.0, -30.0, 0.0 ]
    roll_deg: 0.0
    pan_deg: -3.0
    tilt_deg: 1.5
    half_angle_deg: 35.0
    color: red
    sigma_mm: 2.0
    power: 220.0
    ref_mm: 1000.0
    sweep: { pan_deg: [ -3.0, -3.0 ], tilt_deg: [ -2.0, 9.0 ], period_frames: 8 }
  - name: vertical
    origin_mm: [ 60.0, -30.0, 0.0 ]
    roll_deg: 90.0
    pan_deg: -3.0
    tilt_deg: 1.5
    half_angle_deg: 35.0
    color: red
    sigma_mm: 2.0
    power: 220.0
    ref_mm: 1000.0
    sweep: { pan_deg: [ -22.0, 18.0 ], tilt_deg: [ 1.5, 1.5 ], period_frames: 8 }
