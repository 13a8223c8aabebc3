%YAML:1.0
---
# Z_mm = k / (d_px - d0); coefficients = [k, d0]
format: "binocle.depth_model/1"
model: inverse
name: inverse
coefficients:
   - 3.8389821875993373e+04
   - 1.1134502207701726e+00
min_disparity_px: 1.4812500000000000e+01
max_disparity_px: 1.4250000000000000e+02
scores:
   best: 1
   converged: 1
   cv_folds: 8
   cv_mae_mm: 3.9804279101396631e+01
   cv_method: loo
   cv_rmse_mm: 8.6896066535475640e+01
   iterations: 5
   mae_mm: 7.6998638472998167e+00
   mape_percent: 1.7655879260760829e+00
   max_abs_error_mm: 1.6919998052881283e+01
   parameters: 2
   r2: 9.9985015707805358e-01
   rmse_mm: 9.9839500074768477e+00
meta: "binocle-fitdepth 0.1.0 at 2026-12-24T20:05:17Z: /work/main/build/bin/binocle-fitdepth /work/main/data/seed002_table3.csv -o model.yaml"
