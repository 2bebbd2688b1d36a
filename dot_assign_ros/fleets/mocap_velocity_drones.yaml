# Velocity-controlled drones seen by motion capture (issue 23): poses in, velocities out.
#
# The vehicle: a flight stack's velocity controller (Gazebo's MulticopterVelocityControl,
# a Crazyflie's cmd_vel, a mobile base) that follows v_cmd with a first-order lag,
# p' = v, v' = (v_cmd - v) / tau, tau = 0.1 s: a user model with velocity inputs, so the
# commands go out as geometry_msgs/msg/TwistStamped (twist.linear = v_cmd, in `map`).
# The states: geometry_msgs/msg/PoseStamped per rigid body from the vrpn_mocap bridge
# (/vrpn_mocap/<body>/pose, in `map`), each member's full state estimated by a Kalman
# filter on its own model; only the bridge node named in state_publisher is believed.
#
#   state  /vrpn_mocap/cf1/pose  geometry_msgs/msg/PoseStamped   read BEST_EFFORT, VOLATILE, depth 1
#   cmd    /cf1/cmd_vel          geometry_msgs/msg/TwistStamped  sent RELIABLE, VOLATILE, depth 10
#
# Checked as tests/graph/test_vehicles.py flies it (3 mm noise, 10 % dropped, 120 Hz).
name: mocap_velocity_drones
control_period: 0.02
state_publisher: /vrpn_mocap/client_node      # the one mocap bridge whose poses count
models:
  velocity_drone:                              # x y z vx vy vz; inputs vx vy vz (m/s)
    A: [[0, 0, 0, 1, 0, 0], [0, 0, 0, 0, 1, 0], [0, 0, 0, 0, 0, 1],
        [0, 0, 0, -10, 0, 0], [0, 0, 0, 0, -10, 0], [0, 0, 0, 0, 0, -10]]
    B: [[0, 0, 0], [0, 0, 0], [0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10]]
    Q: [[4, 0, 0, 0, 0, 0], [0, 4, 0, 0, 0, 0], [0, 0, 4, 0, 0, 0],
        [0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]]
    R: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    state_names: [x, y, z, vx, vy, vz]
    input_names: [vx, vy, vz]
    input_kind: velocity
agents:
  - {name: cf1, model: velocity_drone, state_topic: vrpn_mocap/cf1/pose,
     state_type: geometry_msgs/msg/PoseStamped, measurement_noise: {position: 0.001},
     command_topic: cf1/cmd_vel, command_type: geometry_msgs/msg/TwistStamped}
  - {name: cf2, model: velocity_drone, state_topic: vrpn_mocap/cf2/pose,
     state_type: geometry_msgs/msg/PoseStamped, measurement_noise: {position: 0.001},
     command_topic: cf2/cmd_vel, command_type: geometry_msgs/msg/TwistStamped}
targets:
  - {name: pad1, model: velocity_drone, goal: [1.0, 0.5, 1.0, 0, 0, 0],
     state_topic: vrpn_mocap/pad1/pose, state_type: geometry_msgs/msg/PoseStamped}
  - {name: pad2, model: velocity_drone, goal: [-1.0, 0.5, 1.0, 0, 0, 0],
     state_topic: vrpn_mocap/pad2/pose, state_type: geometry_msgs/msg/PoseStamped}
