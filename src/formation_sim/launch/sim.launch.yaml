# ros2 launch formation_sim sim.launch.yaml world:=office_door robots:=3
# Starts the simulator, the map server and one formation_localization observer per robot
# (robot0 .. robot{robots-1}, namespace /robotK). Followers also extract from scan_hokuyo.
launch:
- arg: {name: world, default: office_door, description: "world name (formation_sim/worlds/<world>.yaml)"}
- arg: {name: robots, default: '3', description: number of robots 1..5}
- arg: {name: seed, default: '0', description: seed of the simulated noise}
- arg: {name: real_time_factor, default: '1.0', description: sim seconds per wall second}
- arg: {name: lockstep, default: 'false', description: sim waits after each scan for lockstep_barrier}
- arg: {name: lockstep_barrier, default: '', description: "'' = every robot's cmd_vel; else a MissionStatus topic stamped >= the scan"}
- arg: {name: lockstep_control_period, default: '0.0', description: "with lockstep, also hold at each multiple of this [s, sim] for every controller's cmd_vel; 0 = off"}
- arg: {name: respawn, default: 'false', description: "restart a robot's observer (and, in the mission, md_ekf and the controllers) respawn_delay after it dies"}
- arg: {name: respawn_delay, default: '5.0', description: '[s, wall]'}
- arg: {name: observations_topic, default: observations, description: "where the observers publish (relative to /robotK); a test relay republishes to observations"}
- arg: {name: offboard_nice, default: '0', description: "nice value of the processes that stand in for other computers (the sim, the followers' observers); 0 = none (README 'Leader compute')"}
- arg: {name: spacing, default: '0.0', description: "spawn spacing [m]; 0 = the world's spawn.spacing"}
- arg: {name: unmapped_boxes, default: 'true', description: "false: leave out the world's boxes that are not in the prior map (soak laps)"}
- node:
    pkg: formation_sim
    exec: sim
    launch-prefix: nice -n $(var offboard_nice)
    name: sim
    output: screen
    param:
    - {from: $(find-pkg-share formation_sim)/config/sim.yaml}
    - {name: world, value: $(var world)}
    - {name: robots, value: $(var robots)}
    - {name: seed, value: $(var seed)}
    - {name: real_time_factor, value: $(var real_time_factor)}
    - {name: lockstep, value: $(var lockstep)}
    - {name: lockstep_barrier, value: $(var lockstep_barrier)}
    - {name: lockstep_control_period, value: $(var lockstep_control_period)}
    - {name: spacing, value: $(var spacing)}
    - {name: unmapped_boxes, value: $(var unmapped_boxes)}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_sim
    exec: map_server
    name: map_server
    output: screen
    param:
    - {from: $(find-pkg-share formation_sim)/config/map_server.yaml}
    - {name: world, value: $(var world)}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_localization
    exec: observer
    name: observer
    respawn: $(var respawn)
    respawn_delay: $(var respawn_delay)
    namespace: robot0
    if: $(eval '$(var robots) > 0')
    output: screen
    remap:
    - {from: observations, to: $(var observations_topic)}
    param:
    - {from: $(find-pkg-share formation_localization)/config/observer.yaml}
    - {name: robot_id, value: robot0}
    - {name: use_sim_time, value: true}
- node:
    pkg: formation_localization
    exec: observer
    launch-prefix: nice -n $(var offboard_nice)
    name: observer
    respawn: $(var respawn)
    respawn_delay: $(var respawn_delay)
    namespace: robot1
    if: $(eval '$(var robots) > 1')
    output: screen
    remap:
    - {from: observations, to: $(var observations_topic)}
    param:
    - {from: $(find-pkg-share formation_localization)/config/observer.yaml}
    - {name: robot_id, value: robot1}
    - {name: use_sim_time, value: true}
    - {name: scan_topics, value: [scan, scan_hokuyo]}
    - {name: range_sigma, value: [0.005, 0.01]}
    - {name: range_sigma_relative, value: [0.0, 0.01]}
    - {name: range_bias_sigma, value: [0.008660254037844387, 0.0]}
- node:
    pkg: formation_localization
    exec: observer
    launch-prefix: nice -n $(var offboard_nice)
    name: observer
    respawn: $(var respawn)
    respawn_delay: $(var respawn_delay)
    namespace: robot2
    if: $(eval '$(var robots) > 2')
    output: screen
    remap:
    - {from: observations, to: $(var observations_topic)}
    param:
    - {from: $(find-pkg-share formation_localization)/config/observer.yaml}
    - {name: robot_id, value: robot2}
    - {name: use_sim_time, value: true}
    - {name: scan_topics, value: [scan, scan_hokuyo]}
    - {name: range_sigma, value: [0.005, 0.01]}
    - {name: range_sigma_relative, value: [0.0, 0.01]}
    - {name: range_bias_sigma, value: [0.008660254037844387, 0.0]}
- node:
    pkg: formation_localization
    exec: observer
    launch-prefix: nice -n $(var offboard_nice)
    name: observer
    respawn: $(var respawn)
    respawn_delay: $(var respawn_delay)
    namespace: robot3
    if: $(eval '$(var robots) > 3')
    output: screen
    remap:
    - {from: observations, to: $(var observations_topic)}
    param:
    - {from: $(find-pkg-share formation_localization)/config/observer.yaml}
    - {name: robot_id, value: robot3}
    - {name: use_sim_time, value: true}
    - {name: scan_topics, value: [scan, scan_hokuyo]}
    - {name: range_sigma, value: [0.005, 0.01]}
    - {name: range_sigma_relative, value: [0.0, 0.01]}
    - {name: range_bias_sigma, value: [0.008660254037844387, 0.0]}
- node:
    pkg: formation_localization
    exec: observer
    launch-prefix: nice -n $(var offboard_nice)
    name: observer
    respawn: $(var respawn)
    respawn_delay: $(var respawn_delay)
    namespace: robot4
    if: $(eval '$(var robots) > 4')
    output: screen
    remap:
    - {from: observations, to: $(var observations_topic)}
    param:
    - {from: $(find-pkg-share formation_localization)/config/observer.yaml}
    - {name: robot_id, value: robot4}
    - {name: use_sim_time, value: true}
    - {name: scan_topics, value: [scan, scan_hokuyo]}
    - {name: range_sigma, value: [0.005, 0.01]}
    - {name: range_sigma_relative, value: [0.0, 0.01]}
    - {name: range_bias_sigma, value: [0.008660254037844387, 0.0]}
