"""roverslam.sim: the dynamics simulator that produces ground truth (terrain, wheels, vehicle)."""
