# Observer (one per robot): laser scans -> line and corner features -> observations.
# Run: ros2 run formation_localization observer --ros-args -r __ns:=/robot1 \
#        -p robot_id:=robot1 --params-file <share>/formation_localization/config/observer.yaml
# Defaults here equal the defaults in observer_node.py.
/**:
  ros__parameters:
    use_sim_time: true
    # robot_id: ''             # empty: taken from the namespace (/robot1 -> robot1)
    scan_topics: [scan]        # followers with a Hokuyo: [scan, scan_hokuyo]
    # Range noise per scan topic (one value applies to all): sigma = max(range_sigma, rel * r).
    # SICK LMS-200 about 5 mm 1 sigma (FACTS, unverified); Hokuyo URG-04LX +-10 mm to 1 m,
    # 1 % beyond (FACTS, unverified) -> [0.005, 0.01] and [0.0, 0.01] for [scan, scan_hokuyo].
    range_sigma: [0.005]                 # [m]
    range_sigma_relative: [0.0]          # [-]
    # Range offset common to a whole scan (systematic error), 1 sigma per topic: the SICK's
    # +-15 mm (FACTS, unverified) as a uniform offset -> 0.015/sqrt(3); Hokuyo: 0.
    range_bias_sigma: [0.008660254037844387]   # [m]
    laser_mounts: [0.0, 0.0, 0.0]        # laser pose in base_link [x m, y m, yaw rad] per topic
    split_threshold: 0.03                # [m]
    split_sigma_factor: 4.0              # [-]
    min_points: 8                        # [-]
    min_length: 0.4                      # [m]
    break_angle_deg: 10.0                # [deg]
    break_sigma_factor: 3.0              # [-]
    max_beam_gap: 3                      # [-]
    max_residual_ratio: 3.0              # [-]
    fit_confidence: 0.999                # [-] residual chi2 quantile of the bend (split) test
    residual_floor: 0.002                # [m]
    merge_max_gap: 0.5                   # [m] below a door width: an open door is not bridged
    extract_corners: true
    corner_min_angle_deg: 60.0           # [deg]
    corner_max_gap: 0.3                  # [m]
