# The paper's hardest traversable case (Sec. II-B, Fig. 2b): a 21 deg slope of drift soil,
# where the paper's steady slip is ~0.71. The site is the paper's uniform slope (no relief):
# the mission drives up 30 m among rocks with the paper's sensors at a steady slip of 0.74
# (`roverslam traverse` reports it as steady_slip; `roverslam slope --soil drift --slope 21`
# gives 0.746 on a plane), so this scores the slip-estimating EKF (ekf-slip) where wheel
# odometry overstates the motion about fourfold. With the default relief (roughness_m 0.1)
# the rover stalls: the model climbs drift up to about 21.7 deg, and the relief tilts the
# six-wheel contact plane by 1.35 deg (sd) about 21 deg, past 21.65 deg on 40 % of the path;
# the traverse stops immobilised at y = 0.2 m (docs/design/slope_traverse.md).
#   roverslam generate scenarios/slope21_drift.yaml --out runs/slope21
#   roverslam bench runs/slope21 --variants dr,ekf,ekf-all-fej,ekf-slip --out runs/slope21-bench
name: slope21-drift
site:
  extent_m: [-40.0, 40.0, -20.0, 70.0]
  slope_deg: 21.0
  slope_azimuth_deg: 90.0
  soil: drift
  roughness_m: 0.0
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
