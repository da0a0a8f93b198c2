# A dense rock field for the closed loop (docs/design/navigation.md, "Dense rock fields"):
# Golombek & Rapp (1997) cumulative fractional area F(0) = k = 15 % (k = 0.15; the rocks of
# 0.4 m and more, the only ones placed, cover F(0.4) = 4.9 % of the ground, about 0.17 a
# square metre), a 30 m traverse. The disc of the footprint's half diagonal closes such a
# field; the planner falls back to the footprint's swept half width (sim/planner.py
# ``Clearance``). The site reaches past the planner's box so that no route skirts the field.
#   roverslam navigate scenarios/dense_nav.yaml --map known --pose truth --out runs/dense-known
#   roverslam navigate scenarios/dense_nav.yaml --map perceived --pose ekf-all-fej --out runs/dense
#   .venv/bin/python -m benchmarks.bench_navigate_dense --seeds 10 --jobs 2
name: dense-nav
site:
  extent_m: [-40.0, 40.0, -40.0, 70.0]
  resolution_m: 0.5
  rocks:
    model: golombek
    abundance_k: 0.15
    on_path: 0
mission:
  start_m: [0.0, 0.0]
  start_heading_deg: 90.0
  target_m: [0.0, 30.0]
  approach_radius_m: 5.0
sensors:
  lidar:
    columns: 256
    period_s: 60.0
    max_range_m: 15.0
dynamics:
  planner_clearance_m: 0.1
  steer_max_deg: 16.0
  lookahead_m: 1.0
  planner_resolution_m: 0.25
  max_time_s: 9000.0
