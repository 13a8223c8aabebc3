%YAML:1.0
---
# Family: a plain or textured wall 0.4-2 m ahead (yaw +-30 deg, pitch +-15 deg) lit by 1-4 fixed line
# lasers of any orientation (roll 0-180 deg: horizontal, vertical and diagonal stripes), red or green,
# of drawn power and sheet thickness, seen by a stereo pair with drawn distortion; laser-off frames too.
name: walls_lasers_family
frames: 1
rig:
  image_width: 640
  image_height: 480
  left: { fx: { uniform: [ 600.0, 800.0 ] }, fy: 700.0, cx: 319.5, cy: 239.5, dist: [ { uniform: [ -0.35, 0.0 ] }, { uniform: [ 0.0, 0.12 ] }, 0.0, 0.0, 0.0 ] }
  right: { fx: 701.0, fy: 700.5, cx: 320.5, cy: 238.5, dist: [ { uniform: [ -0.35, 0.0 ] }, { uniform: [ 0.0, 0.12 ] }, 0.0, 0.0, 0.0 ] }
  baseline_mm: { uniform: [ 80.0, 160.0 ] }
  right_rotation_deg: [ { uniform: [ -0.3, 0.3 ] }, { uniform: [ -0.3, 0.3 ] }, { uniform: [ -0.3, 0.3 ] } ]
  sensor: { noise_sigma: { uniform: [ 0.5, 4.0 ] }, shot_gain: { uniform: [ 0.0, 0.04 ] }, ambient: { uniform: [ 0.2, 0.7 ] }, headlight: { uniform: [ 0.1, 0.4 ] }, exposure: { log_uniform: [ 0.7, 1.3 ] }, vignetting: { uniform: [ 0.0, 0.4 ] }, gamma: { uniform: [ 1.0, 2.2 ] }, defocus_px: { choice: [ 0.0, { uniform: [ 0.3, 1.0 ] } ], weights: [ 1.0, 1.0 ] }, jpeg_quality: { choice: [ 100, { int: [ 70, 95 ] } ], weights: [ 1.0, 2.0 ] } }
  mount_height_mm: 300.0
  mount_pitch_deg: 0.0
rig_pose: { position_mm: [ 0.0, 1000.0, 0.0 ], pitch_deg: 0.0 }
materials:
  - { name: floor, type: texture, albedo: 0.4, contrast: 0.4, scale_mm: 60.0, octaves: 4, seed: { int: [ 1, 99999 ] } }
  - { name: wall, type: { choice: [ plain, texture, texture, carpet, wallpaper ] }, grain_mm: { uniform: [ 1.0, 5.0 ] }, period_mm: { uniform: [ 30.0, 200.0 ] }, motif_cells: { int: [ 3, 12 ] }, specular: { choice: [ 0.0, { uniform: [ 0.05, 0.5 ] } ] }, shininess: { log_uniform: [ 5.0, 80.0 ] }, albedo: { uniform: [ 0.25, 0.9 ] }, contrast: { uniform: [ 0.1, 0.6 ] }, scale_mm: { log_uniform: [ 5.0, 100.0 ] }, octaves: { int: [ 2, 6 ] }, seed: { int: [ 1, 99999 ] } }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: quad, name: wall, material: wall, center_mm: [ { uniform: [ -100.0, 100.0 ] }, 1000.0, { uniform: [ 400.0, 2000.0 ] } ], size_mm: [ 6000.0, 4000.0 ], yaw_deg: { uniform: [ -30.0, 30.0 ] }, pitch_deg: { uniform: [ -15.0, 15.0 ] } }
lasers:
  - repeat: { int: [ 1, 4 ] }
    item: { name: laser, origin_mm: [ { uniform: [ 20.0, 100.0 ] }, { uniform: [ -60.0, 60.0 ] }, 0.0 ], roll_deg: { uniform: [ 0.0, 180.0 ] }, pan_deg: { uniform: [ -8.0, 8.0 ] }, tilt_deg: { uniform: [ -8.0, 8.0 ] }, half_angle_deg: { uniform: [ 20.0, 35.0 ] }, color: { choice: [ red, green ] }, sigma_mm: { uniform: [ 0.5, 3.0 ] }, power: { log_uniform: [ 120.0, 400.0 ] }, ref_mm: 1000.0, fixed: 1 }
