# The paper's scenario stretched to a 3 km traverse: the site 600 m x 3,150 m, the target at
# (300, 3000) m, up to 420,000 s of driving (about 4,700 LIDAR epochs at the paper's 60 s),
# with the paper's rock density (200 rocks on 400 m x 400 m, so 2,362 here). Every variant
# must run to its end at this length (benchmarks/bench_graph_scale.py).
#   roverslam generate scenarios/long_3km.yaml --out runs/long_3km --no-point-files
#   python -m benchmarks.bench_graph_scale --data runs/long_3km
name: long_3km
site:
  extent_m: [-150.0, 450.0, -25.0, 3125.0]
  rocks:
    count: 2362
mission:
  target_m: [300.0, 3000.0]
dynamics:
  max_time_s: 420000.0
