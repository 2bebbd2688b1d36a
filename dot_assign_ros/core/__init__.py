# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Pure core of dot_assign_ros: models, LQT pricing, assignment, world, simulator.

Nothing here imports rclpy; the nodes call into it.

Importing the core pins every BLAS library that numpy and scipy load to one thread, in
whatever process imports it (a node, a study worker, a test, a user's script). The core's
matrices are at most 24 × 24 and gain nothing from threads (two are up to 2.3× slower when
the other core is busy), and OpenBLAS picks its kernels, and so the last bits of a result,
by thread count: with one rule everywhere, results compared across processes are equal bit
for bit on one machine.
"""

import numpy  # noqa: F401  (loads numpy's OpenBLAS before the pin)
import scipy.linalg  # noqa: F401  (scipy ships its own OpenBLAS)
import threadpoolctl

#: Threads of every BLAS library in a process that imported the core.
BLAS_THREADS = 1
threadpoolctl.threadpool_limits(limits=BLAS_THREADS, user_api='blas')
