%YAML:1.0
---
# Family: 1-8 textured boxes (50-800 mm wide, 100-600 mm tall, yaw +-45 deg) between 0.3 and 4 m on a
# textured floor, sometimes a touching pair, some cut by the image border, in front of a back wall;
# textures (noise, carpet grain, dots, wallpaper), albedo, gloss, lighting, noise, gamma, vignetting,
# blur, JPEG and lens distortion drawn too. Draw one scene:
#   binocle-synth data/families/boxes.yaml --draw K -o DIR
name: boxes_family
frames: 1
rig:
  image_width: 640
  image_height: 480
  left: { fx: { uniform: [ 560.0, 840.0 ] }, fy: 700.0, cx: { uniform: [ 309.5, 329.5 ] }, cy: { uniform: [ 229.5, 249.5 ] }, dist: [ { uniform: [ -0.35, 0.0 ] }, { uniform: [ 0.0, 0.12 ] }, 0.0, 0.0, 0.0 ] }
  baseline_mm: { uniform: [ 60.0, 160.0 ] }
  right_rotation_deg: [ { uniform: [ -0.3, 0.3 ] }, { uniform: [ -0.3, 0.3 ] }, { uniform: [ -0.3, 0.3 ] } ]
  sensor: { noise_sigma: { uniform: [ 0.5, 4.0 ] }, shot_gain: { uniform: [ 0.0, 0.05 ] }, ambient: { uniform: [ 0.3, 0.8 ] }, headlight: { uniform: [ 0.1, 0.5 ] }, exposure: { log_uniform: [ 0.6, 1.5 ] }, vignetting: { uniform: [ 0.0, 0.5 ] }, gamma: { uniform: [ 1.0, 2.2 ] }, defocus_px: { choice: [ 0.0, { uniform: [ 0.3, 1.5 ] } ], weights: [ 1.0, 1.0 ] }, motion_blur_px: { choice: [ 0.0, { uniform: [ 0.5, 3.0 ] } ], weights: [ 2.0, 1.0 ] }, motion_blur_deg: { uniform: [ 0.0, 180.0 ] }, jpeg_quality: { choice: [ 100, { int: [ 60, 95 ] } ], weights: [ 1.0, 2.0 ] } }
  mount_height_mm: { uniform: [ 250.0, 450.0 ] }
  mount_pitch_deg: { uniform: [ 4.0, 14.0 ] }
materials:
  - { name: floor, type: { choice: [ texture, texture, carpet, dots, stripes ] }, grain_mm: { uniform: [ 2.0, 8.0 ] }, density: { uniform: [ 0.05, 0.5 ] }, radius_mm: { uniform: [ 2.0, 6.0 ] }, specular: { choice: [ 0.0, { uniform: [ 0.05, 0.5 ] } ] }, shininess: { log_uniform: [ 5.0, 80.0 ] }, albedo: { uniform: [ 0.1, 0.9 ] }, contrast: { uniform: [ 0.2, 0.7 ] }, scale_mm: { log_uniform: [ 10.0, 120.0 ] }, octaves: { int: [ 3, 6 ] }, period_mm: { uniform: [ 200.0, 600.0 ] }, orientation_deg: { uniform: [ 0.0, 180.0 ] }, square: 0, seed: { int: [ 1, 99999 ] } }
  - { name: wall, type: { choice: [ texture, texture, plain, wallpaper ] }, period_mm: { uniform: [ 100.0, 400.0 ] }, motif_cells: { int: [ 3, 12 ] }, albedo: { uniform: [ 0.2, 0.9 ] }, contrast: { uniform: [ 0.1, 0.5 ] }, scale_mm: { log_uniform: [ 40.0, 300.0 ] }, octaves: { int: [ 3, 6 ] }, seed: { int: [ 1, 99999 ] } }
  - repeat: 3
    item: { name: box, type: { choice: [ texture, texture, carpet, dots, wallpaper, dot ] }, grain_mm: { uniform: [ 1.0, 6.0 ] }, density: { uniform: [ 0.1, 1.0 ] }, radius_mm: { uniform: [ 1.0, 4.0 ] }, period_mm: { uniform: [ 20.0, 120.0 ] }, motif_cells: { int: [ 3, 12 ] }, specular: { choice: [ 0.0, { uniform: [ 0.05, 0.6 ] } ] }, shininess: { log_uniform: [ 5.0, 80.0 ] }, albedo: { uniform: [ 0.1, 0.9 ] }, contrast: { uniform: [ 0.2, 0.8 ] }, scale_mm: { log_uniform: [ 8.0, 80.0 ] }, octaves: { int: [ 2, 5 ] }, sigma_mm: { uniform: [ 20.0, 80.0 ] }, color: [ { uniform: [ 0.6, 1.0 ] }, { uniform: [ 0.6, 1.0 ] }, { uniform: [ 0.6, 1.0 ] } ], seed: { int: [ 1, 99999 ] } }
objects:
  - { kind: floor, name: floor, material: floor }
  - { kind: wall, name: back_wall, material: wall, from_mm: [ -6000.0, { uniform: [ 4600.0, 7000.0 ] } ], to_mm: [ 6000.0, { uniform: [ 4600.0, 7000.0 ] } ], height_mm: 3000.0 }
  - repeat: { int: [ 1, 7 ] }
    item: { kind: box, name: box, material: { choice: [ box_0, box_1, box_2 ] }, on_floor: 1, center_mm: [ { uniform: [ -1800.0, 1800.0 ] }, 0.0, { uniform: [ 500.0, 4000.0 ] } ], size_mm: [ { log_uniform: [ 50.0, 800.0 ] }, { uniform: [ 100.0, 600.0 ] }, { log_uniform: [ 50.0, 800.0 ] } ], yaw_deg: { uniform: [ -45.0, 45.0 ] } }
  - repeat: { int: [ 0, 1 ] }
    item: { kind: box, name: touching, material: { choice: [ box_0, box_1, box_2 ] }, center_mm: [ 0.0, 0.0, 0.0 ], size_mm: [ { uniform: [ 100.0, 600.0 ] }, { uniform: [ 100.0, 600.0 ] }, { uniform: [ 100.0, 600.0 ] } ], beside_previous: 0.0 }
draw: { separate: { kinds: [ box ], gap_mm: 100.0 }, visible: { kinds: [ box ], margin_px: 40.0, min_depth_mm: 300.0 } }
