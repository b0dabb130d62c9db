# Formation controllers for a leader and two followers (robot0..robot2).
# ros2 launch formation_control control.launch.yaml [use_sim_time:=true]
launch:
  - arg: {name: use_sim_time, default: 'true'}
  - node:
      pkg: formation_control
      exec: leader
      name: leader
      param:
        - {from: $(find-pkg-share formation_control)/config/leader.yaml}
        - {name: use_sim_time, value: $(var use_sim_time)}
  - node:
      pkg: formation_control
      exec: follower
      name: follower_robot1
      param:
        - {from: $(find-pkg-share formation_control)/config/follower.yaml}
        - {name: robot_id, value: robot1}
        - {name: use_sim_time, value: $(var use_sim_time)}
  - node:
      pkg: formation_control
      exec: follower
      name: follower_robot2
      param:
        - {from: $(find-pkg-share formation_control)/config/follower.yaml}
        - {name: robot_id, value: robot2}
        - {name: use_sim_time, value: $(var use_sim_time)}
