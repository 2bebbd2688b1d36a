# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""ROS plumbing shared by the nodes and the tools.

QoS, the topic table, parameters, gated intake, process and signals, executors,
supervision, Fast DDS shared memory.

It imports the core and msg_conversions, never the nodes or the tools.
"""
