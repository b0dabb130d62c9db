# The whole mission (paper Algorithms 1 and 2) as separate processes over DDS:
#   ros2 launch formation_sim mission.launch.yaml scenario:=door_opens robots:=3 [real_time_factor:=1.0]
# sim + map_server + one observer per robot (sim.launch.yaml), the leader's md_ekf, risk_map,
# global_planner, local_planner, the leader and one follower per follower robot, the
# mission_monitor (the launch ends with it: on_exit shutdown) and the MCAP recorder.
# Parameters, in increasing priority: each package's config/<node>.yaml, the scenario file
# config/scenarios/<scenario>.yaml (one section per node), the spawn-dependent file
# config/formations/<world>_<robots>.yaml (MD-EKF initial poses, spacing), then the launch args.
launch:
- arg: {name: scenario, default: door_opens, description: 'door_risky | door_safe | door_opens | door_risky_short | loop_250m (config/scenarios/<scenario>.yaml)'}
- arg: {name: robots, default: '3', description: 'number of robots 2..5 (2 line, 3 triangle, 4 square, 5 pentagon)'}
- arg: {name: real_time_factor, default: '1.0', description: sim seconds per wall second}
- arg: {name: lockstep, default: 'false', description: "sim holds /clock after each scan until the local planner has answered it (/planning/local_status stamped >= the scan): results independent of CPU load"}
- arg: {name: seed, default: '0', description: seed of the simulated noise}
- arg: {name: filter, default: md_ekf, description: 'the leader''s filter: md_ekf (paper) | ekf | schmidt | joint'}
- arg: {name: results_dir, default: results, description: 'directory of <results_dir>/<scenario>/ (summary.json, figures, mission.mcap)'}
- arg: {name: record, default: 'true', description: record every topic into <results_dir>/<scenario>/mission.mcap}
- arg: {name: live_view, default: 'false', description: 'serve every topic to Foxglove on ws://127.0.0.1:<live_view_port>'}
- arg: {name: live_view_port, default: '8765', description: WebSocket port of the live view}
- arg: {name: figures, default: 'true', description: write the PNG figures at the end}
- arg: {name: timeout, default: '0.0', description: 'mission time limit [s, sim]; 0 = the scenario file''s'}
- arg: {name: respawn, default: 'false', description: "restart a robot's observer (and, in the mission, md_ekf and the controllers) respawn_delay after it dies"}
- arg: {name: respawn_delay, default: '5.0', description: '[s, wall]'}
- arg: {name: observations_topic, default: observations, description: "observers' output topic under /robotK (fault tests put a lossy relay between it and /robotK/observations)"}
- arg: {name: wall_timeout, default: '0.0', description: 'mission wall-time limit [s]; 0 = none'}
- arg: {name: stop_on_collision, default: 'true', description: 'end the mission at the first collision (false: keep running, e.g. under the fuzzer; the collisions still count)'}
- arg: {name: offboard_nice, default: '0', description: "nice value of the processes that would not run on the leader's computer (sim, followers' observers and controllers, recorder, live view, monitor); 0 = none (README 'Leader compute')"}
- arg: {name: unmapped_boxes, default: 'true', description: "false: the sim and the monitor leave out the world's boxes that are not in the prior map (soak laps: loop_250m's box leaves 1 m each side of the corridor, no lap could close)"}
- arg: {name: laps, default: 'false', description: "lap mode (soak runs, tooling/soak.py): the monitor drives the scenario's lap_goals round and round (leg by leg global paths) until the timeout"}
# scenario -> world (a scenario not listed here is a world name itself)
- let:
    name: world
    value: "$(eval '\\'office_door_closed\\' if \\'$(var scenario)\\' in (\\'door_risky\\', \\'door_safe\\') else (\\'office_door_opens\\' if \\'$(var scenario)\\' == \\'door_opens\\' else (\\'office_door_closed_short\\' if \\'$(var scenario)\\' == \\'door_risky_short\\' else \\'$(var scenario)\\'))')"
- let: {name: scenario_file, value: $(find-pkg-share formation_sim)/config/scenarios/$(var scenario).yaml}
- let: {name: formation_file, value: $(find-pkg-share formation_sim)/config/formations/$(var world)_$(var robots).yaml}
- include:
    file: $(find-pkg-share formation_sim)/launch/sim.launch.yaml
    arg:
    - {name: world, value: $(var world)}
    - {name: robots, value: $(var robots)}
    - {name: seed, value: $(var seed)}
    - {name: real_time_factor, value: $(var real_time_factor)}
    - {name: lockstep, value: $(var lockstep)}
    - {name: lockstep_barrier, value: /planning/local_status}
    - {name: lockstep_control_period, value: '0.1'}   # the controllers' period (formation_control rate 10 Hz)
    - {name: observations_topic, value: $(var observations_topic)}
    - {name: respawn, value: $(var respawn)}
    - {name: respawn_delay, value: $(var respawn_delay)}
    - {name: offboard_nice, value: $(var offboard_nice)}
    - {name: unmapped_boxes, value: $(var unmapped_boxes)}
    - {name: spacing, value: '1.65'}   # = mission_config.CONTROL_SPACING (the sim shrinks it where it does not fit)
- node:
    pkg: formation_localization
    exec: md_ekf
    respawn: $(var respawn)
    respawn_delay: $(var respawn_delay)
    name: md_ekf
    output: screen
    param:
    - {from: $(find-pkg-share formation_localization)/config/md_ekf.yaml}
    - {from: $(var scenario_file)}
    - {from: $(var formation_file)}
    - {name: checkpoint_file, value: $(var results_dir)/$(var scenario)/md_ekf_checkpoint.npz}
    - {name: filter, value: $(var filter)}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_planning
    exec: risk_map
    name: risk_map
    output: screen
    param:
    - {from: $(find-pkg-share formation_planning)/config/risk_map.yaml}
    - {from: $(var scenario_file)}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_planning
    exec: global_planner
    name: global_planner
    output: screen
    param:
    - {from: $(find-pkg-share formation_planning)/config/global_planner.yaml}
    - {from: $(var scenario_file)}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_planning
    exec: local_planner
    name: local_planner
    output: screen
    param:
    - {from: $(find-pkg-share formation_planning)/config/local_planner.yaml}
    - {from: $(var scenario_file)}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_control
    exec: leader
    respawn: $(var respawn)
    respawn_delay: $(var respawn_delay)
    name: leader
    output: screen
    param:
    - {from: $(find-pkg-share formation_control)/config/leader.yaml}
    - {from: $(var scenario_file)}
    - {from: $(var formation_file)}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_control
    exec: follower
    launch-prefix: nice -n $(var offboard_nice)
    respawn: $(var respawn)
    respawn_delay: $(var respawn_delay)
    name: follower_robot1
    if: $(eval '$(var robots) > 1')
    output: screen
    param:
    - {from: $(find-pkg-share formation_control)/config/follower.yaml}
    - {from: $(var scenario_file)}
    - {from: $(var formation_file)}
    - {name: robot_id, value: robot1}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_control
    exec: follower
    launch-prefix: nice -n $(var offboard_nice)
    respawn: $(var respawn)
    respawn_delay: $(var respawn_delay)
    name: follower_robot2
    if: $(eval '$(var robots) > 2')
    output: screen
    param:
    - {from: $(find-pkg-share formation_control)/config/follower.yaml}
    - {from: $(var scenario_file)}
    - {from: $(var formation_file)}
    - {name: robot_id, value: robot2}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_control
    exec: follower
    launch-prefix: nice -n $(var offboard_nice)
    respawn: $(var respawn)
    respawn_delay: $(var respawn_delay)
    name: follower_robot3
    if: $(eval '$(var robots) > 3')
    output: screen
    param:
    - {from: $(find-pkg-share formation_control)/config/follower.yaml}
    - {from: $(var scenario_file)}
    - {from: $(var formation_file)}
    - {name: robot_id, value: robot3}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_control
    exec: follower
    launch-prefix: nice -n $(var offboard_nice)
    respawn: $(var respawn)
    respawn_delay: $(var respawn_delay)
    name: follower_robot4
    if: $(eval '$(var robots) > 4')
    output: screen
    param:
    - {from: $(find-pkg-share formation_control)/config/follower.yaml}
    - {from: $(var scenario_file)}
    - {from: $(var formation_file)}
    - {name: robot_id, value: robot4}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_sim
    exec: recorder
    launch-prefix: nice -n $(var offboard_nice)
    name: recorder
    if: $(var record)
    output: screen
    param:
    - {name: output, value: $(var results_dir)/$(var scenario)/mission.mcap}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_sim
    exec: live_view
    launch-prefix: nice -n $(var offboard_nice)
    name: live_view
    if: $(var live_view)
    output: screen
    param:
    - {name: port, value: $(var live_view_port)}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_sim
    exec: mission_monitor
    launch-prefix: nice -n $(var offboard_nice)
    name: mission_monitor
    output: screen
    on_exit: shutdown
    param:
    - {from: $(var scenario_file)}
    - {from: $(var formation_file)}
    - {name: scenario, value: $(var scenario)}
    - {name: world, value: $(var world)}
    - {name: robots, value: $(var robots)}
    - {name: results_dir, value: $(var results_dir)}
    - {name: figures, value: $(var figures)}
    - {name: timeout_override, value: $(var timeout)}
    - {name: wall_timeout, value: $(var wall_timeout)}
    - {name: stop_on_collision, value: $(var stop_on_collision)}
    - {name: laps, value: $(var laps)}
    - {name: unmapped_boxes, value: $(var unmapped_boxes)}
    - {name: use_sim_time, value: true}
