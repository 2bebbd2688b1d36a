# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The graph's nodes (assignment, controllers, recorder, markers) and the timings of two.

sim_node's (``sim_lockstep``, ``sim_live``) and the assignment node's
(``assignment_lockstep``, ``assignment_live``): one strategy a node is built with.

Each node module is thin: parameters, publishers and subscriptions over the core.
"""
