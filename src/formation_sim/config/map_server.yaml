# formation_sim map_server: serves maps/<world>.npz (or map_file) on /map/features.
map_server:
  ros__parameters:
    world: office_door
    map_file: ''
    frame_id: map
    use_sim_time: true
