# The seed paper's scenario (roverslam's defaults: the 400 m x 400 m site, 200 rocks, the
# paper's LIDAR every 60 s) on drift soil tilted 5 deg, rising towards +y (the mission's main
# direction). The rover's steady slip there is several times the constant prior
# (estimation.slip_mean, from cloddy soil); this scores the slip prior of the estimators:
# estimation.slip_prior predicted (the terramechanics' slip at the IMU's pitch) against
# constant, beside ekf-slip, which estimates the slip.
#   roverslam generate scenarios/drift5.yaml --out runs/drift5
#   roverslam bench runs/drift5 --variants ekf,ekf-slip --out runs/drift5-bench
#   python benchmarks/bench_slip_prediction.py
name: drift5
site:
  slope_deg: 5.0
  slope_azimuth_deg: 90.0
  soil: drift
