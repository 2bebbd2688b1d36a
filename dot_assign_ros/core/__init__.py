"""Pure core of dot_assign_ros: models, LQT pricing, assignment, world, simulator.

Nothing here imports rclpy; the nodes call into it.
"""
