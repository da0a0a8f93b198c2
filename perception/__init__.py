"""roverslam.perception: LIDAR rendering with Open3D and landmark extraction."""
