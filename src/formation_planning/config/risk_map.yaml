# formation_planning risk_map node (paper section 3.1). Load with --ros-args --params-file.
risk_map:
  ros__parameters:
    resolution: 0.17   # risk grid cell size [m]; 0.17 reproduces Fig. 3 on office_door (README)
    samples: 1000      # joint-Gaussian samples; per-cell standard error <= 0.5/sqrt(samples)
    seed: 0            # sampling seed
    margin: 1.0        # grid margin around the features [m]
