# The paper's scenario with twice its rocks (400 instead of 200 on the same site): more
# landmarks in view, more chances to associate wrongly.
#   roverslam suite run dense --workers 2 --out runs/suite-dense
name: dense
version: 1
description: the paper's scenario, 200 and 400 rocks, seeds 0:10
seeds: "0:10"
variants: [dr, ekf, ekf-all-fej, isam2]
pairs: ["ekf-all-fej:ekf", "isam2:ekf"]
entries:
  - name: rocks-200
  - name: rocks-400
    set: {site.rocks.count: 400}
