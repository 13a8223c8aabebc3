%YAML:1.0
---
# binocle rig: millimetres, pixels; X_right = R * X_left + T; see docs/formats.md
meta: "binocle-synth 0.1.0 at 2026-12-24T20:05:15Z: /work/main/build/bin/binocle-synth /work/main/data/scenes/boxes.yaml -o ds (true calibration of scene boxes)"
image_width: 640
image_height: 480
distortion_model: plumb_bob
K1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 700., 0., 3.1950000000000000e+02, 0., 700.,
       2.3950000000000000e+02, 0., 0., 1. ]
D1: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -2.9999999999999999e-02, 1.0000000000000000e-02, 0., 0., 0. ]
K2: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 700., 0., 3.1950000000000000e+02, 0., 700.,
       2.3950000000000000e+02, 0., 0., 1. ]
D2: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -2.9999999999999999e-02, 1.0000000000000000e-02, 0., 0., 0. ]
R: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1., 0., 0., 0., 1., 0., 0., 0., 1. ]
T: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -120., 0., 0. ]
E: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 0., 0., 0., 0., 0., 120., 0., -120., 0. ]
F: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 0., 0., 0., 0., 0., 1.7142857142857137e-01, 0.,
       -1.7142857142857137e-01, -2.5471688250685735e-15 ]
R1: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1., 0., 0., 0., 1., 0., 0., 0., 1. ]
R2: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1., 0., 0., 0., 1., 0., 0., 0., 1. ]
P1: !!opencv-matrix
   rows: 3
   cols: 4
   dt: d
   data: [ 6.9762214540421019e+02, 0., 3.1950000000000000e+02, 0., 0.,
       6.9762214540421019e+02, 2.3950000000000000e+02, 0., 0., 0., 1.,
       0. ]
P2: !!opencv-matrix
   rows: 3
   cols: 4
   dt: d
   data: [ 6.9762214540421019e+02, 0., 3.1950000000000000e+02,
       -8.3714657448505226e+04, 0., 6.9762214540421019e+02,
       2.3950000000000000e+02, 0., 0., 0., 1., 0. ]
Q: !!opencv-matrix
   rows: 4
   cols: 4
   dt: d
   data: [ 1., 0., 0., -3.1950000000000000e+02, 0., 1., 0.,
       -2.3950000000000000e+02, 0., 0., 0., 6.9762214540421019e+02, 0.,
       0., 8.3333333333333332e-03, 0. ]
mount_height_mm: 300.
mount_pitch_deg: 8.
