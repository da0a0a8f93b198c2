# The paper's scenario under two real LIDARs (beam tables in perception/lidar.py); the range
# and noise fields stay the paper's (80 m, sigma_r 2 cm), the beams and columns the preset's.
#   roverslam suite run lidars --workers 2 --out runs/suite-lidars
name: lidars
version: 1
description: the paper's scenario with a VLP-16 and an OS1-128, seeds 0:10
seeds: "0:10"
variants: [dr, ekf, ekf-all-fej, isam2]
entries:
  - name: vlp16
    set: {sensors.lidar.preset: VLP-16}
  - name: os1-128
    set: {sensors.lidar.preset: OS1-128}
