# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Tools over the graph: the runner that starts it, bag analysis, studies, figures."""
