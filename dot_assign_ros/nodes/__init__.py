# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The graph's nodes (assignment, controllers, recorder, markers) and sim_node's timings.

Each node module is thin: parameters, publishers and subscriptions over the core.
"""
