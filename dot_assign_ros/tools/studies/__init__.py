# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The paper's studies: many reference-simulator runs on a Dask cluster, their statistics."""
