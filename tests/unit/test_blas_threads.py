# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""One BLAS thread in every process that imports the core (core/__init__.py).

OpenBLAS picks its kernels by thread count, so the last bits of a result depend on it: the
mixed 3v3 reference run below costs 21580978.885547604 on 2 threads and 21580978.8855476 on
one on this project's machines. Each check runs in a fresh interpreter, as a node, a study
worker or a user's script would.
"""

import json
import os
import subprocess
import sys

import pytest

PROBE = r"""
import json, sys
import threadpoolctl
import numpy, scipy.linalg
before = [lib['num_threads'] for lib in threadpoolctl.threadpool_info()
          if lib['user_api'] == 'blas']
import dot_assign_ros.core
after = [lib['num_threads'] for lib in threadpoolctl.threadpool_info()
         if lib['user_api'] == 'blas']
from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.core.simulator import simulate
costs = [simulate(builtin_scenario(model, 3, seed=5), 'dyn').total_cost
         for model in ('mixed', 'quadcopter', 'double_integrator')]
print(json.dumps({'before': before, 'after': after, 'costs': [c.hex() for c in costs]}))
"""


def _probe(threads: int) -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS=str(threads))
    done = subprocess.run([sys.executable, '-c', PROBE], env=env, capture_output=True,
                          text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


@pytest.mark.numerics
def test_importing_the_core_pins_every_blas_library_to_one_thread():
    probe = _probe(threads=2)
    assert probe['before'], 'numpy and scipy loaded no BLAS that threadpoolctl sees'
    if len(os.sched_getaffinity(0)) > 1:        # OpenBLAS takes no more threads than cores
        assert all(n == 2 for n in probe['before']), probe
    assert probe['after'] == [1] * len(probe['before']), probe


@pytest.mark.numerics
def test_a_result_does_not_depend_on_the_blas_threads_a_process_starts_with():
    one, two = _probe(threads=1), _probe(threads=2)
    assert one['costs'] == two['costs']
