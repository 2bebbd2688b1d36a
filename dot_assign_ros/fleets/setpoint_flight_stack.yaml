# A setpoint-tracking flight stack (issue 23): full states in, full-state setpoints out.
#
# The vehicle: MAVROS (setpoint_trajectory/local) or rotors_simulator, tracking
# trajectory_msgs/msg/MultiDOFJointTrajectory setpoints with its own controller. Each
# command is one joint (the agent's name): point 0 is the position, velocity and
# acceleration the double integrator predicts when the command acts, then 5 look-ahead
# points of the closed loop, a control period apart; at least 10 a second even while a
# safe command is held (min_command_rate). The states: nav_msgs/msg/Odometry in ENU, `map`
# (MAVROS's local_position/odom).
#
#   state  /uav1/mavros/local_position/odom        nav_msgs/msg/Odometry                    read BEST_EFFORT, VOLATILE, depth 1
#   cmd    /uav1/mavros/setpoint_trajectory/local  trajectory_msgs/msg/MultiDOFJointTrajectory  sent RELIABLE, VOLATILE, depth 10
#
# Checked as tests/graph/test_vehicles.py flies it (a PD tracker of point 0).
name: setpoint_flight_stack
control_period: 0.02
agents:
  - {name: uav1, model: double_integrator, state_topic: uav1/mavros/local_position/odom,
     command_topic: uav1/mavros/setpoint_trajectory/local,
     command_type: trajectory_msgs/msg/MultiDOFJointTrajectory, min_command_rate: 10}
  - {name: uav2, model: double_integrator, state_topic: uav2/mavros/local_position/odom,
     command_topic: uav2/mavros/setpoint_trajectory/local,
     command_type: trajectory_msgs/msg/MultiDOFJointTrajectory, min_command_rate: 10}
targets:
  - {name: t1, model: double_integrator, goal: [2, 0, 1.5, 0, 0, 0]}
  - {name: t2, model: double_integrator, goal: [-2, 0, 1.5, 0, 0, 0]}
