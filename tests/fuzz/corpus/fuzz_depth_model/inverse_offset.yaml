%YAML:1.0
---
# Z_mm = k / (d_px - d0) + c; coefficients = [k, d0, c]
format: "binocle.depth_model/1"
model: inverse
name: inverse+c
coefficients:
   - 4.0157033139222192e+04
   - 5.7848826102544093e-01
   - -2.0832659875798136e+01
min_disparity_px: 1.4812500000000000e+01
max_disparity_px: 1.4250000000000000e+02
scores:
   best: 1
   converged: 1
   cv_folds: 8
   cv_mae_mm: 3.5989053827446043e+01
   cv_method: loo
   cv_rmse_mm: 7.9201321214732488e+01
   iterations: 4
   mae_mm: 5.2500957908103416e+00
   mape_percent: 1.4056693283068546e+00
   max_abs_error_mm: 1.1910256713341596e+01
   parameters: 3
   r2: 9.9993617013777192e-01
   rmse_mm: 6.5162274439036736e+00
meta: "binocle-fitdepth 0.1.0 at 2026-12-24T20:05:17Z: /work/main/build/bin/binocle-fitdepth /work/main/data/seed002_table3.csv -o model_inv.yaml --inverse-offset"
