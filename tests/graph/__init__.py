# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0
