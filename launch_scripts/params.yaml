# ROS 2 parameters of perpetua's nodes (ros2 launch, or any node program
# with --ros-args --params-file launch_scripts/params.yaml). Every key is a
# declared parameter; an unknown one or one of the wrong type is refused.
/**:
  ros__parameters:
    # World/experiment TOML merged over the embedded defaults; "" = the thesis's.
    world_file: ""
    # Configuration overrides, as perpetua --set, e.g. ["world.acceptance_radius=0.9"].
    set: []

physics:
  ros__parameters:
    # x, y, z of each UAV's start, metres (UAV 0, then UAV 1).
    starts: [-2.0, 1.0, 2.0, -1.0, 1.0, 3.0]
    seed: 1
    # Simulated seconds per wall second; 0 = as fast as possible.
    real_time_factor: 1.0
    # 0 = run until stopped.
    duration_s: 300.0
    # internal: publish /clock; external: follow a /clock from elsewhere.
    clock_source: internal
    lockstep: false
    # The clock starts once every UAV has its first goal (the action server
    # acknowledges tick 0 then), not while the controllers still discover.
    start_with_goals: true

action_server:
  ros__parameters:
    uavs: 2
    # enhanced with rmw_fastrtps (Jazzy's default), cyclone with rmw_cyclonedds.
    service_mapping: enhanced
    lockstep: false

uav_controller_0:
  ros__parameters:
    uav_id: 0
    uavs: 2
    algorithm: q_htn
    seed: 1
    service_mapping: enhanced
    lockstep: false

uav_controller_1:
  ros__parameters:
    uav_id: 1
    uavs: 2
    algorithm: q_htn
    seed: 2
    service_mapping: enhanced
    lockstep: false
