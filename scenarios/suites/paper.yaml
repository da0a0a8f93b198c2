# The seed paper's scenario (roverslam's defaults: the 400 m x 400 m site, 200 rocks, the
# paper's LIDAR every 60 s), ten seeds.
#   roverslam suite run paper --variants dr,ekf,ekf-fej,isam2 --workers 2 --out runs/suite-paper
name: paper
version: 1
description: the paper's scenario, seeds 0:10
seeds: "0:10"
variants: [dr, ekf, ekf-all, ekf-fej, ekf-all-fej, isam2]
entries:
  - name: paper          # no file: the paper's scenario
