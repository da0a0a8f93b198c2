# The paper's hardest traversable case (Sec. II-B, Fig. 2b): a 21 deg slope of drift soil,
# where the paper's steady slip is ~0.71 (`roverslam slope --soil drift` gives ours). The
# mission drives straight up 30 m among rocks with the paper's sensors; in roverslam's traverse
# the rover stalls near the start (wheels turning, slip near 1, the whole 40,000 s), so this
# scores the slip-estimating EKF (ekf-slip) where wheel odometry overstates the motion by
# three orders of magnitude.
#   roverslam generate scenarios/slope21_drift.yaml --out runs/slope21
#   roverslam bench runs/slope21 --variants dr,ekf,ekf-all-fej,ekf-slip --out runs/slope21-bench
name: slope21-drift
site:
  extent_m: [-40.0, 40.0, -20.0, 70.0]
  slope_deg: 21.0
  slope_azimuth_deg: 90.0
  soil: drift
  rocks:
    count: 80
    on_path: 0
mission:
  start_m: [0.0, 0.0]
  start_heading_deg: 90.0
  target_m: [0.0, 30.0]
  approach_radius_m: 5.0
estimation:
  slip_mean: 0.7
  slip_sigma: 0.1
dynamics:
  max_time_s: 40000.0
