# A PX4-style NED world (issue 23): positions north-east-down, no bridge node.
#
# frame: ned converts every state in ((x, y, z) -> (y, x, -z) into the models' ENU) and
# every command out, and reads the goals below as NED. PX4 offboard falls back to its
# failsafe unless a setpoint stream arrives at >= 2 Hz: min_command_rate keeps 5 Hz even
# while a safe command is held. The states: nav_msgs/msg/Odometry in NED (a PX4 odometry
# bridge or simulator); the commands: MultiDOFJointTrajectory full-state setpoints in NED.
# For px4_msgs/msg/TrajectorySetpoint itself, register a command adapter (docs/VEHICLES.md).
#
#   state  /px4_1/odom      nav_msgs/msg/Odometry                        read BEST_EFFORT, VOLATILE, depth 1
#   cmd    /px4_1/setpoint  trajectory_msgs/msg/MultiDOFJointTrajectory  sent RELIABLE, VOLATILE, depth 10
#
# Checked as tests/graph/test_vehicles.py flies NED worlds (full states and poses).
name: px4_ned
frame: ned
control_period: 0.02
agents:
  - {name: px4_1, model: double_integrator, state_topic: px4_1/odom,
     command_topic: px4_1/setpoint, command_type: trajectory_msgs/msg/MultiDOFJointTrajectory,
     min_command_rate: 5}
  - {name: px4_2, model: double_integrator, state_topic: px4_2/odom,
     command_topic: px4_2/setpoint, command_type: trajectory_msgs/msg/MultiDOFJointTrajectory,
     min_command_rate: 5}
targets:
  - {name: t1, model: double_integrator, goal: [3, 1, -2, 0, 0, 0]}    # NED: 2 m up
  - {name: t2, model: double_integrator, goal: [-3, 1, -2, 0, 0, 0]}
