# Planning stack: risk map, global minimum-risk planner, local planner (paper section 3).
# The goal comes from config/global_planner.yaml (override with a params file).
launch:
  - arg: {name: threshold_mode, default: exact}
  - node:
      pkg: formation_planning
      exec: risk_map
      name: risk_map
      param:
        - {from: $(find-pkg-share formation_planning)/config/risk_map.yaml}
        - {name: use_sim_time, value: true}
  - node:
      pkg: formation_planning
      exec: global_planner
      name: global_planner
      param:
        - {from: $(find-pkg-share formation_planning)/config/global_planner.yaml}
        - {name: threshold_mode, value: $(var threshold_mode)}
        - {name: use_sim_time, value: true}
  - node:
      pkg: formation_planning
      exec: local_planner
      name: local_planner
      param:
        - {from: $(find-pkg-share formation_planning)/config/local_planner.yaml}
        - {name: use_sim_time, value: true}
