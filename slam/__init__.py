"""roverslam.slam: dead reckoning, EKF-SLAM, GTSAM factor graphs, KISS-ICP, and metrics."""
