#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Reference simulator speed: wall ms a run, and the results they must not change.

    python benchmarks/bench_reference.py [--repeats 30]

Cases (issue 24's target: 10v10 dyn digital ≤ 15 ms a run):

* ``double_integrator`` 10v10 dyn digital (the built-in scenario, seed 0, 5 s at 50 Hz);
* ``double_integrator`` 100v100 emd digital (re-plans every period);
* ``lab`` 10v10 dyn digital with safety_radius 0.3 (the filter and the separation monitor).

Each run is timed in-process after one warm-up (Riccati designs are not cached across
runs: each run builds its own Pricing, as a study's does). Prints min and median and each
case's total cost and closest approach, which a faster core must reproduce bit for bit.
BLAS is held to one thread (importing dot_assign_ros.core does it).
"""

from __future__ import annotations

import argparse
import datetime
from pathlib import Path
import platform
import sys
import time

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent))

from dot_assign_ros.core.scenario import builtin_scenario, lab_arena  # noqa: E402
from dot_assign_ros.core.simulator import simulate  # noqa: E402
import numpy as np  # noqa: E402

CASES = (
    ('double_integrator 10v10 dyn', lambda: builtin_scenario('double_integrator', 10, seed=0),
     'dyn'),
    ('double_integrator 100v100 emd',
     lambda: builtin_scenario('double_integrator', 100, seed=0), 'emd'),
    ('lab 10v10 dyn, r = 0.3 m', lambda: lab_arena(10, seed=0, safety_radius=0.3), 'dyn'),
)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=30, help='timed runs a case')
    args = parser.parse_args(argv)
    print(f'# {datetime.date.today()} {platform.node()} python {platform.python_version()}')
    print('| case | min ms | median ms | total cost | min separation m |')
    print('|---|---|---|---|---|')
    for name, make, policy in CASES:
        scenario = make()
        simulate(scenario, policy, 'digital')
        times = []
        for _ in range(args.repeats if '100v100' not in name else max(3, args.repeats // 6)):
            started = time.perf_counter()
            result = simulate(scenario, policy, 'digital')
            times.append(time.perf_counter() - started)
        print(f'| {name} | {1e3 * min(times):.2f} | {1e3 * float(np.median(times)):.2f} | '
              f'{result.total_cost!r} | {result.separation.min_separation!r} |')
    return 0


if __name__ == '__main__':
    sys.exit(main())
