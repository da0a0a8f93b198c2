# Slopes: the paper's scenario tilted 6 deg (rising towards +y, the mission's main
# direction) with the slip the estimators should expect there (cloddy soil, 0.062 uphill:
# datasets/config/estimation.py Estimation), and the paper's hardest case, 21 deg of drift soil
# (scenarios/slope21_drift.yaml, a uniform slope: the rover climbs at a steady slip of ~0.74,
# near the paper's 0.71; a test of the slip-estimating EKF).
#   roverslam suite run slope --variants dr,ekf,ekf-slip --workers 2 --out runs/suite-slope
name: slope
version: 2
description: a 6 deg slope of cloddy soil and a 21 deg slope of drift, seeds 0:10
seeds: "0:10"
variants: [dr, ekf, ekf-slip]
entries:
  - name: slope6-cloddy
    set: {site.slope_deg: 6.0, estimation.slip_mean: 0.062}
  - name: slope21-drift
    file: ../slope21_drift.yaml
