# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Pure core of dot_assign_ros: models, LQT pricing, assignment, world, simulator.

Nothing here imports rclpy; the nodes call into it.
"""
