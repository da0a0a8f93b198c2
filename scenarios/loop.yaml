# Five laps of a closed 30 m x 30 m route among the rocks, with the paper's sensors: the
# scenario where the first-estimates-Jacobian EKF (ekf-fej) and the standard EKF part ways
# (repeated re-observation of the same landmarks; Huang, Mourikis & Roumeliotis 2010).
#   roverslam generate scenarios/loop.yaml --out runs/loop
#   roverslam sweep scenarios/loop.yaml --seeds 0:50 --variants dr,ekf,ekf-fej,ekf-all,ekf-all-fej --workers 2 --out runs/loop-mc
name: loop
site:
  extent_m: [-30.0, 60.0, -30.0, 60.0]
  rocks:
    count: 60
    on_path: 0
mission:
  start_m: [0.0, 0.0]
  start_heading_deg: 0.0
  via_m: [[30.0, 0.0], [30.0, 30.0], [0.0, 30.0]]
  target_m: [0.0, 0.0]
  laps: 5
  approach_radius_m: 5.0
dynamics:
  max_time_s: 90000.0
