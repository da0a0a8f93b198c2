# The CI scenario (scenarios/ci.yaml: a 60 m traverse among 40 rocks, a VLP-16 every 120 s),
# three seeds: a suite that runs in minutes.
#   roverslam suite run ci --out runs/suite-ci
name: ci
version: 1
description: scenarios/ci.yaml, seeds 0:3
seeds: "0:3"
variants: [dr, ekf, ekf-all-fej, isam2]
entries:
  - file: ../ci.yaml
