#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Planning benchmark: cost-matrix build and assignment for large swarms.

    python benchmarks/bench_plan.py [--sizes 100 1000 5000 10000] [--quick]

Prints markdown tables and writes ``benchmarks/results/plan.json``. Sections:

1. **plan**: capability-aware plan (``make_plan(policy='dyn')``: cost matrix +
   assignment + pair costs) for n = m agents and targets, double integrator and
   quadcopter, POT (``ot.emd``) and scipy (``linear_sum_assignment``), with the
   cost-matrix build and the solve timed separately. Each case runs in its own
   subprocess (so peak RSS, ``ru_maxrss``, is the case's own) with a timeout.
   Targets: 1000×1000 quadcopter plan < 0.2 s; 10000×10000 double integrator
   < 25 s within 3 GB.
2. **naive**: one Riccati solve per agent–target pair (a ``ContinuousLQT`` per
   pair) against one shared solve per model pair (:class:`Pricing`).
3. **write bound**: the cost-matrix build against the time to write n·m
   float64 once (fresh allocation, first touch; and into a warm buffer).
4. **threads**: OpenBLAS 1 vs 2 threads (threadpoolctl) on small products, one
   ``DigitalLQT`` construction and one 5v5 continuous simulation, with the
   other core idle and busy (a busy-loop process).
5. **numItermax**: whether ``ot.emd`` with its default ``numItermax`` stops
   early, whether :func:`solve_assignment` raises then, and how many
   iterations the network simplex needs at 5000 and 10000.
6. **reduce** (only with ``--sections reduce``): the solve on the cost matrix
   as priced against the row/column-reduced one :func:`solve_assignment`
   passes, same optimum, n = 1000 and 5000.
7. **sparse** (issue 11): the certified sparse solver on the cost's low-rank
   factors (``Pricing.cost_factors`` + ``solve_assignment(backend='sparse')``;
   C is never formed), n = m up to 10⁵, with its certificate (gap bound,
   pricing rounds, violating rows per round, share of the n·m reduced costs
   computed), wall and CPU time and peak RSS. Targets: double integrator 10⁴
   < 3 s and < 0.5 GB, quadcopter 10⁴ < 6 s and < 0.5 GB, double integrator
   10⁵ certified < 120 s within 4 GB. ``--sparse-sizes`` sets the sizes; the
   scaling figure (plan time vs n, sparse against the dense rows of section 1)
   goes to ``benchmarks/results/plan_scaling.png``.

States follow the paper's distributions: an n-agent swarm is stacked from
⌈n/1000⌉ seeded built-in scenarios (seeds 0, 1, ...).
"""

from __future__ import annotations

import argparse
import itertools
import json
import os
from pathlib import Path
import platform
import resource
import statistics
import subprocess
import sys
import time

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from dot_assign_ros.core.assignment_sparse import SPARSE_STARTS  # noqa: E402 (REPO on the path)

MODELS = ('double_integrator', 'quadcopter')
BACKENDS = ('pot', 'scipy')
CHUNK = 1000                       # agents per stacked built-in scenario (≤ MAX_ENTITIES / 2)
MEMORY_LIMIT_BYTES = 12 * 2**30    # address-space cap per case, protects the shared machine
TARGETS = {('quadcopter', 1000): 0.2, ('double_integrator', 10000): 25.0}
TARGET_RSS_MB = {('double_integrator', 10000): 3 * 1024}


# ======================================================================== cases
# Each case runs in a fresh interpreter: `bench_plan.py --case '<json>'` prints JSON lines.

def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # KiB on Linux


def _emit(record: dict):
    print(json.dumps(record), flush=True)


def _states(model: str, n: int):
    """Agent states (n, d), target states (n, d), goals (n, d) after the paper."""
    import numpy as np
    from dot_assign_ros.core.scenario import builtin_scenario
    parts = []
    for seed, start in enumerate(range(0, n, CHUNK)):
        scenario = builtin_scenario(model, min(CHUNK, n - start), seed=seed)
        parts.append((scenario.agent_states, scenario.target_states, scenario.target_goals))
    return tuple(np.vstack(p) for p in zip(*parts)), scenario.models, scenario.control_period


def case_plan(model: str, n: int, backend: str, mode: str, repeats: int):
    from dot_assign_ros.core.planning import make_plan, PlanOptions, PlanSide, Pricing
    (x, y, g), models, period = _states(model, n)
    start = time.perf_counter()
    pricing = Pricing(models, mode, period)
    pricing.pair(model, model)
    design = time.perf_counter() - start
    baseline = _rss_mb()
    sides = dict(agents=PlanSide(range(n), [model] * n, x),
                 targets=PlanSide(range(n), [model] * n, y, g))
    runs = []
    for _ in range(repeats):
        start, cpu = time.perf_counter(), time.process_time()
        plan = make_plan(pricing, 'dyn', 0.0, **sides, options=PlanOptions(backend))
        total = time.perf_counter() - start
        runs.append(dict(plan_s=total, plan_cpu_s=time.process_time() - cpu,
                         cost_matrix_s=plan.cost_matrix_time, solve_s=plan.solve_time))
        del plan
    best = min(runs, key=lambda r: r['plan_s'])
    _emit(dict(best, design_s=design, repeats=repeats, baseline_rss_mb=baseline,
               peak_rss_mb=_rss_mb(), loadavg=os.getloadavg()))


def case_sparse(model: str, n: int, mode: str, check: bool, sparse_start: str = 'auto',
                pricing_threads: int = 1):
    """Factors + certified sparse solve of the n×n plan; ``check``: the dense optimum too."""
    import numpy as np
    from dot_assign_ros.core.assignment import solve_assignment
    from dot_assign_ros.core.planning import Pricing
    (x, y, g), models, period = _states(model, n)
    start = time.perf_counter()
    pricing = Pricing(models, mode, period)
    pricing.prepare([model], [model], sparse=True)        # Riccati + compiled kernels
    design = time.perf_counter() - start
    baseline = _rss_mb()
    start, cpu = time.perf_counter(), time.process_time()
    cost = pricing.cost_factors([model] * n, x, [model] * n, y, g)
    factors = time.perf_counter() - start
    result = solve_assignment(cost, backend='sparse', sparse_start=sparse_start,
                              pricing_threads=pricing_threads)
    total = time.perf_counter() - start
    cert = result.certificate
    record = dict(plan_s=total, plan_cpu_s=time.process_time() - cpu, factors_s=factors,
                  solve_s=result.compute_time, design_s=design, solver=result.backend,
                  objective=result.objective, baseline_rss_mb=baseline, peak_rss_mb=_rss_mb(),
                  loadavg=os.getloadavg())
    if cert is not None:
        record.update(certified=cert.certified, gap_bound=cert.gap_bound,
                      relative_gap_bound=cert.gap_bound / abs(result.objective),
                      worst_reduced_cost=cert.worst_reduced_cost, rounds=cert.rounds,
                      candidate_edges=cert.candidate_edges,
                      priced_share=cert.priced_pairs / (n * n), phases_s=cert.timings,
                      violating_rows=[h['violating_rows'] for h in cert.history],
                      start=cert.start, pricing_threads=pricing_threads,
                      first_free_rows=cert.history[0]['free_rows_after_reduction'],
                      first_solve_s=cert.history[0]['solve_s'])
    if check:
        dense = solve_assignment(cost.dense(), backend='scipy')
        record.update(scipy_objective=dense.objective,
                      objective_rel_diff=abs(result.objective - dense.objective)
                      / abs(dense.objective), same_assignment=bool(np.array_equal(
                          dense.agent_to_target, result.agent_to_target)))
    _emit(record)


def case_write(n: int, repeats: int):
    """Time to write n·n float64 once: fresh (allocation + first touch) and warm."""
    import numpy as np
    fresh, warm = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        a = np.empty((n, n))
        a.fill(1.0)
        fresh.append(time.perf_counter() - start)
        start = time.perf_counter()
        a.fill(2.0)
        warm.append(time.perf_counter() - start)
        del a
    _emit(dict(fresh_s=min(fresh), warm_s=min(warm),
               warm_bandwidth_gb_s=n * n * 8 / min(warm) / 1e9))


def case_naive(model: str, n: int):
    """n² per-pair Riccati solves vs one shared solve, on the same states."""
    import numpy as np
    from dot_assign_ros.core.lqt import ContinuousLQT
    from dot_assign_ros.core.planning import Pricing
    (x, y, g), models, period = _states(model, n)
    lin = models[model]
    start, cpu = time.perf_counter(), time.process_time()
    naive = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            lqt = ContinuousLQT(lin, lin)
            naive[i, j] = lqt.pair_costs(x[i:i + 1], y[j:j + 1], g[j:j + 1])[0]
    naive_s, naive_cpu_s = time.perf_counter() - start, time.process_time() - cpu
    shared_runs = []
    for _ in range(5):                       # cheap: best of 5 against load spikes
        start, cpu = time.perf_counter(), time.process_time()
        shared = Pricing(models, 'continuous', period).cost_matrix(
            [model] * n, x, [model] * n, y, g)
        shared_runs.append((time.perf_counter() - start, time.process_time() - cpu))
    shared_s, shared_cpu_s = min(shared_runs)
    rel = float(np.max(np.abs(naive - shared)) / np.max(np.abs(shared)))
    _emit(dict(naive_s=naive_s, naive_cpu_s=naive_cpu_s, per_solve_ms=1e3 * naive_s / n**2,
               shared_s=shared_s, shared_cpu_s=shared_cpu_s, ratio=naive_s / shared_s,
               cpu_ratio=naive_cpu_s / max(shared_cpu_s, 1e-9),
               riccati_solves_naive=n * n, riccati_solves_shared=1, max_rel_diff=rel,
               loadavg=os.getloadavg()))


def case_threads(busy: bool, scale: int):
    import numpy as np
    from threadpoolctl import threadpool_info, threadpool_limits
    from dot_assign_ros.core.lqt import DigitalLQT
    from dot_assign_ros.core.models import get_model
    from dot_assign_ros.core.scenario import builtin_scenario
    from dot_assign_ros.core.simulator import simulate
    rng = np.random.default_rng(0)
    products = 10 ** scale
    di, quad = get_model('double_integrator'), get_model('quadcopter')
    scenario = builtin_scenario('double_integrator', 5, seed=0)

    def matmuls(k):
        a, b = rng.normal(size=(k, k)), rng.normal(size=(k, k))

        def work():
            for _ in range(products):
                a @ b
        return work

    workloads = {
        f'{products} products 12×12': matmuls(12),
        f'{products} products 24×24': matmuls(24),
        'DigitalLQT double integrator (12-state)': lambda: DigitalLQT(di, di, 0.02),
        'DigitalLQT quadcopter (24-state)': lambda: DigitalLQT(quad, quad, 0.01),
        'simulate 5v5 DI continuous (dyn)': lambda: simulate(scenario, 'dyn', 'continuous'),
    }
    repeats = {'simulate 5v5 DI continuous (dyn)': 3}
    out = {}
    for name, work in workloads.items():
        out[name] = {}
        for threads in (1, 2):
            with threadpool_limits(limits=threads, user_api='blas'):
                work()                                   # warm-up
                times = []
                for _ in range(repeats.get(name, 7)):
                    start = time.perf_counter()
                    work()
                    times.append(time.perf_counter() - start)
            out[name][str(threads)] = statistics.median(times)
    _emit(dict(busy=busy, times_s=out, loadavg=os.getloadavg(),
               threadpool_info=threadpool_info()))


def case_numitermax(n: int, caps: list, check_raises: bool):
    """Solve the n×n DI plan's LP with ot.emd at increasing numItermax caps."""
    import numpy as np
    import ot
    from dot_assign_ros.core.assignment import AssignmentError, solve_assignment
    from dot_assign_ros.core.planning import Pricing
    (x, y, g), models, period = _states('double_integrator', n)
    C = Pricing(models, 'digital', period).cost_matrix(['double_integrator'] * n, x,
                                                       ['double_integrator'] * n, y, g)
    if check_raises:
        start = time.perf_counter()
        try:
            solve_assignment(C, 'pot', num_iter_max=100_000)
            raised = None
        except AssignmentError as err:
            raised = str(err)
        _emit(dict(kind='raises', n=n, num_iter_max=100_000, raised=raised,
                   seconds=time.perf_counter() - start))
    weights = np.full(n, 1.0 / n)
    for cap in caps:
        start = time.perf_counter()
        _, log = ot.emd(weights, weights, C, numItermax=int(cap), log=True)
        _emit(dict(kind='cap', n=n, num_iter_max=int(cap), result_code=int(log['result_code']),
                   warning=log['warning'], cost=float(log['cost']),
                   seconds=time.perf_counter() - start))
        if log['result_code'] == 1:
            break


def case_reduce(model: str, n: int, backend: str):
    """The solve on the cost matrix as priced vs row/column-reduced (same optimum)."""
    import numpy as np
    from dot_assign_ros.core import assignment_dense
    from dot_assign_ros.core.planning import Pricing
    (x, y, g), models, period = _states(model, n)
    C = Pricing(models, 'digital', period).cost_matrix([model] * n, x, [model] * n, y, g)
    solve = {'pot': lambda M: assignment_dense._solve_pot(M, None, None),
             'scipy': lambda M: assignment_dense._solve_scipy(M, None)}[backend]
    record = dict(model=model, n=n, backend=backend)
    matrices = (('raw', lambda: C.copy()), ('reduced', lambda: assignment_dense._reduced(C)))
    for name, matrix in matrices:
        M = matrix()
        start = time.perf_counter()
        rows = solve(M)
        record[f'{name}_s'] = time.perf_counter() - start
        record[f'{name}_objective'] = float(C[np.arange(n), rows].sum())
    record['speedup'] = record['raw_s'] / record['reduced_s']
    record['objective_rel_diff'] = abs(record['raw_objective'] - record['reduced_objective']) \
        / abs(record['raw_objective'])
    _emit(record)


def run_case(spec: dict):
    from threadpoolctl import threadpool_limits
    kind = spec.pop('kind')
    threads = spec.pop('blas_threads', None)
    case = {'plan': case_plan, 'write': case_write, 'naive': case_naive,
            'threads': case_threads, 'numitermax': case_numitermax,
            'reduce': case_reduce, 'sparse': case_sparse}[kind]
    if kind == 'threads':                       # sets its own limits
        case(**spec)
        return
    with threadpool_limits(limits=threads, user_api='blas'):
        case(**spec)


# ================================================================== orchestrator
def _limit_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT_BYTES, MEMORY_LIMIT_BYTES))


#: BLAS threads in every case but ``threads`` (set by --blas-threads).
BLAS_THREADS = {'value': 1}


def subprocess_case(spec: dict, timeout: float) -> dict:
    """Run one case in a fresh interpreter; returns its JSON lines, or why it failed."""
    spec = dict(spec, blas_threads=BLAS_THREADS['value'])
    cmd = [sys.executable, str(Path(__file__).resolve()), '--case', json.dumps(spec)]
    start = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                              preexec_fn=_limit_memory, cwd=REPO)
    except subprocess.TimeoutExpired as err:
        output = err.stdout.decode() if isinstance(err.stdout, bytes) else (err.stdout or '')
        return dict(status='timeout', timeout_s=timeout, records=_records(output))
    records = _records(proc.stdout)
    if proc.returncode != 0:
        tail = proc.stderr.strip().splitlines()[-3:]
        status = 'out of memory' if 'MemoryError' in proc.stderr else 'error'
        return dict(status=status, returncode=proc.returncode, stderr=tail, records=records)
    return dict(status='ok', wall_s=time.perf_counter() - start, records=records)


def _records(text: str) -> list:
    out = []
    for line in (text or '').splitlines():
        line = line.strip()
        if line.startswith('{'):
            out.append(json.loads(line))
    return out


def _busy_loop():
    proc = subprocess.Popen([sys.executable, '-c',
                             'print("ready", flush=True)\nwhile True:\n    pass'],
                            stdout=subprocess.PIPE, text=True)
    proc.stdout.readline()
    return proc


def _fmt(value, digits=3):
    if value is None:
        return '–'
    if isinstance(value, str):
        return value
    return f'{value:.{digits}g}' if abs(value) < 1000 else f'{value:.0f}'


def bench_plans(sizes, models, backends, mode, timeout, log):
    rows = []
    for model in models:
        for n in sizes:
            for backend in backends:
                repeats = 5 if n <= 1000 else 1
                result = subprocess_case(dict(kind='plan', model=model, n=n, backend=backend,
                                              mode=mode, repeats=repeats), timeout)
                row = dict(model=model, n=n, backend=backend, status=result['status'])
                if result['records']:
                    row.update(result['records'][-1])
                if result['status'] != 'ok':
                    row['detail'] = result.get('stderr') or f'> {timeout:.0f} s'
                target = TARGETS.get((model, n))
                if target is not None and 'plan_s' in row:
                    row['target_s'] = target
                    row['meets_time_target'] = row['plan_s'] < target
                rss_target = TARGET_RSS_MB.get((model, n))
                if rss_target is not None and 'peak_rss_mb' in row:
                    row['target_rss_mb'] = rss_target
                    row['meets_memory_target'] = row['peak_rss_mb'] < rss_target
                rows.append(row)
                log(f'plan {model} n={n} {backend}: {row["status"]} '
                    f'{_fmt(row.get("plan_s"))} s')
    return rows


def table_plans(rows) -> str:
    lines = ['| model | n = m | backend | status | cost matrix (s) | solve (s) | plan (s) | '
             'plan CPU (s) | peak RSS (MB) | Δ RSS (MB) | design (s) | target |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        delta = (r['peak_rss_mb'] - r['baseline_rss_mb']) if 'peak_rss_mb' in r else None
        target = ''
        if 'target_s' in r:
            target = f'< {r["target_s"]} s: {"yes" if r["meets_time_target"] else "NO"}'
        if 'target_rss_mb' in r:
            target += f'; < 3 GB: {"yes" if r["meets_memory_target"] else "NO"}'
        lines.append(f'| {r["model"]} | {r["n"]} | {r["backend"]} | {r["status"]} | '
                     f'{_fmt(r.get("cost_matrix_s"))} | {_fmt(r.get("solve_s"))} | '
                     f'{_fmt(r.get("plan_s"))} | {_fmt(r.get("plan_cpu_s"))} | '
                     f'{_fmt(r.get("peak_rss_mb"), 4)} | '
                     f'{_fmt(delta, 4)} | {_fmt(r.get("design_s"))} | {target} |')
    return '\n'.join(lines)


SPARSE_TARGETS = {('double_integrator', 10000): (3.0, 512),
                  ('quadcopter', 10000): (6.0, 512),
                  ('double_integrator', 100000): (120.0, 4096)}


def bench_sparse(sizes, models, mode, timeout, log, starts=('auto',), pricing_threads=1):
    rows = []
    for model, n, start in itertools.product(models, sizes, starts):
        if model == 'quadcopter' and n > 10000:
            continue
        result = subprocess_case(dict(kind='sparse', model=model, n=n, mode=mode,
                                      check=n <= 2000, sparse_start=start,
                                      pricing_threads=pricing_threads),
                                 timeout * max(1, n // 10000))
        row = dict(model=model, n=n, backend='sparse', status=result['status'],
                   requested_start=start)
        if result['records']:
            row.update(result['records'][-1])
        if result['status'] != 'ok':
            row['detail'] = result.get('stderr') or 'timeout'
        target = SPARSE_TARGETS.get((model, n))
        if target is not None and 'plan_s' in row:
            row['target_s'], row['target_rss_mb'] = target
            row['meets_time_target'] = row['plan_s'] < target[0]
            row['meets_memory_target'] = row['peak_rss_mb'] < target[1]
        rows.append(row)
        log(f'sparse {model} n={n} start {start}: {row["status"]} '
            f'{_fmt(row.get("plan_s"))} s '
            f'(CPU {_fmt(row.get("plan_cpu_s"))} s), gap {_fmt(row.get("gap_bound"))}')
    return rows


def table_sparse(rows) -> str:
    lines = ['| model | n = m | start | threads | status | factors (s) | solve (s) | plan (s) | '
             'plan CPU (s) | peak RSS (MB) | first solve: free rows, s | rounds | '
             'violating rows per round | reduced costs computed | gap bound (relative) | '
             '= scipy | target | load |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        target = ''
        if 'target_s' in r:
            target = (f'< {r["target_s"]:g} s: {"yes" if r["meets_time_target"] else "NO"}; '
                      f'< {r["target_rss_mb"]} MB: '
                      f'{"yes" if r["meets_memory_target"] else "NO"}')
        same = ('–' if 'scipy_objective' not in r else
                f'objective rel. diff {r["objective_rel_diff"]:.1g}')
        violating = ' → '.join(str(v) for v in r.get('violating_rows', []))
        share = f'{100 * r["priced_share"]:.1f} %' if 'priced_share' in r else '–'
        first = (f'{r["first_free_rows"]}, {_fmt(r["first_solve_s"])}'
                 if 'first_free_rows' in r else '–')
        load = _fmt(r['loadavg'][0], 2) if 'loadavg' in r else '–'
        lines.append(f'| {r["model"]} | {r["n"]} | {r.get("start", r.get("requested_start"))} '
                     f'| {r.get("pricing_threads", "–")} | {r["status"]} '
                     f'| {_fmt(r.get("factors_s"))} '
                     f'| {_fmt(r.get("solve_s"))} | {_fmt(r.get("plan_s"))} | '
                     f'{_fmt(r.get("plan_cpu_s"))} | {_fmt(r.get("peak_rss_mb"), 4)} | '
                     f'{first} | {r.get("rounds", "–")} | {violating} | {share} | '
                     f'{_fmt(r.get("relative_gap_bound"), 2)} | {same} | {target} | {load} |')
    return '\n'.join(lines)


def figure_scaling(report, path: Path) -> None:
    """Plan time vs n: the sparse solver against the dense rows of the plan section."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    series = {}
    for row in report.get('plan', []) + report.get('sparse', []):
        if 'plan_s' in row and row.get('status') == 'ok':
            series.setdefault((row['model'], row['backend'], 'wall'), []).append(
                (row['n'], row['plan_s']))
            if row['backend'] == 'sparse':       # CPU: what a loaded machine does not inflate
                series.setdefault((row['model'], 'sparse', 'CPU'), []).append(
                    (row['n'], row['plan_cpu_s']))
    for (model, backend, clock), points in sorted(series.items()):
        points.sort()
        name = 'sparse (certified)' if backend == 'sparse' else backend
        ax.loglog(*zip(*points), marker='o' if backend == 'sparse' else 's',
                  linestyle={'CPU': '-', 'wall': ':' if backend == 'sparse' else '--'}[clock],
                  label=f'{model}, {name}, {clock}')
    ax.set_xlabel('agents n = targets m')
    ax.set_ylabel('plan time (s): cost + solve')
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def bench_write(sizes, plan_rows, timeout, log):
    rows = []
    for n in sizes:
        result = subprocess_case(dict(kind='write', n=n, repeats=5 if n <= 5000 else 2),
                                 timeout)
        row = dict(n=n, status=result['status'], **(result['records'][-1]
                                                    if result['records'] else {}))
        for r in plan_rows:
            if r['n'] == n and r['backend'] == 'scipy' and 'cost_matrix_s' in r:
                row[f'{r["model"]}_build_s'] = r['cost_matrix_s']
                if 'fresh_s' in row:
                    row[f'{r["model"]}_over_fresh'] = r['cost_matrix_s'] / row['fresh_s']
                    row[f'{r["model"]}_over_warm'] = r['cost_matrix_s'] / row['warm_s']
        rows.append(row)
        log(f'write n={n}: {row["status"]}')
    return rows


def table_write(rows) -> str:
    lines = ['| n = m | write n·m f64, fresh (s) | warm (s) | warm GB/s | DI build (s) | '
             'DI / fresh | DI / warm | quad build (s) | quad / fresh | quad / warm |',
             '|---|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(
            f'| {r["n"]} | {_fmt(r.get("fresh_s"))} | {_fmt(r.get("warm_s"))} | '
            f'{_fmt(r.get("warm_bandwidth_gb_s"))} | '
            f'{_fmt(r.get("double_integrator_build_s"))} | '
            f'{_fmt(r.get("double_integrator_over_fresh"), 2)} | '
            f'{_fmt(r.get("double_integrator_over_warm"), 2)} | '
            f'{_fmt(r.get("quadcopter_build_s"))} | {_fmt(r.get("quadcopter_over_fresh"), 2)} '
            f'| {_fmt(r.get("quadcopter_over_warm"), 2)} |')
    return '\n'.join(lines)


def bench_naive(sizes, models, timeout, log):
    rows = []
    for model in models:
        for n in sizes:
            result = subprocess_case(dict(kind='naive', model=model, n=n), timeout)
            row = dict(model=model, n=n, status=result['status'],
                       **(result['records'][-1] if result['records'] else {}))
            rows.append(row)
            log(f'naive {model} n={n}: {row["status"]} ratio {_fmt(row.get("ratio"))}')
    return rows


def table_naive(rows) -> str:
    lines = ['| model | n = m | Riccati solves | per-pair Riccati (s) | per solve (ms) | '
             'shared Riccati (s) | ratio (wall) | ratio (CPU) | max rel. diff |',
             '|---|---|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f'| {r["model"]} | {r["n"]} | {r["n"] ** 2} vs 1 | '
                     f'{_fmt(r.get("naive_s"))} | {_fmt(r.get("per_solve_ms"))} | '
                     f'{_fmt(r.get("shared_s"))} | {_fmt(r.get("ratio"), 4)} | '
                     f'{_fmt(r.get("cpu_ratio"), 4)} | {_fmt(r.get("max_rel_diff"), 2)} |')
    return '\n'.join(lines)


def bench_reduce(sizes, models, backends, timeout, log):
    rows = []
    for model in models:
        for n in sizes:
            for backend in backends:
                result = subprocess_case(dict(kind='reduce', model=model, n=n,
                                              backend=backend), timeout)
                row = dict(model=model, n=n, backend=backend, status=result['status'])
                row.update(result['records'][-1] if result['records'] else {})
                rows.append(row)
                log(f'reduce {model} n={n} {backend}: {row["status"]} speedup '
                    f'{_fmt(row.get("speedup"))}')
    return rows


def table_reduce(rows) -> str:
    lines = ['| model | n = m | backend | solve as priced (s) | solve reduced (s) | speedup | '
             'objective rel. diff |', '|---|---|---|---|---|---|---|']
    for r in rows:
        lines.append(f'| {r["model"]} | {r["n"]} | {r["backend"]} | {_fmt(r.get("raw_s"))} | '
                     f'{_fmt(r.get("reduced_s"))} | {_fmt(r.get("speedup"))} | '
                     f'{_fmt(r.get("objective_rel_diff"), 2)} |')
    return '\n'.join(lines)


def bench_threads(scale, timeout, log):
    out = {}
    for busy in (False, True):
        proc = _busy_loop() if busy else None
        try:
            result = subprocess_case(dict(kind='threads', busy=busy, scale=scale), timeout)
        finally:
            if proc is not None:
                proc.terminate()
                proc.wait()
        out['busy' if busy else 'idle'] = (result['records'][-1] if result['records']
                                           else dict(status=result['status']))
        log(f'threads busy={busy}: {result["status"]}')
    return out


def table_threads(out) -> str:
    lines = ['| workload | other core | 1 thread (s) | 2 threads (s) | 2 / 1 |',
             '|---|---|---|---|---|']
    for condition in ('idle', 'busy'):
        times = out.get(condition, {}).get('times_s', {})
        for name, t in times.items():
            lines.append(f'| {name} | {condition} | {_fmt(t["1"])} | {_fmt(t["2"])} | '
                         f'{t["2"] / t["1"]:.2f} |')
    return '\n'.join(lines)


def bench_numitermax(sizes, timeout, log):
    rows = []
    caps = [100_000, 300_000, 1_000_000, 3_000_000, 10_000_000, 30_000_000, 100_000_000,
            300_000_000, 1_000_000_000]
    for n in sizes:
        result = subprocess_case(dict(kind='numitermax', n=n, caps=caps,
                                      check_raises=True), timeout)
        records = result['records']
        raised = next((r for r in records if r['kind'] == 'raises'), None)
        attempts = [r for r in records if r['kind'] == 'cap']
        solved = [r for r in attempts if r['result_code'] == 1]
        failed = [r for r in attempts if r['result_code'] != 1]
        default_cap = max(100_000, 50 * n * n)
        row = dict(n=n, status=result['status'], attempts=attempts,
                   default_pot_cap_ok=(attempts[0]['result_code'] == 1) if attempts else None,
                   solve_assignment_raises=None if raised is None else
                   raised['raised'] is not None,
                   raised_message=None if raised is None else raised['raised'],
                   needed_above=max((r['num_iter_max'] for r in failed), default=None),
                   needed_at_most=min((r['num_iter_max'] for r in solved), default=None),
                   solve_assignment_default_cap=default_cap)
        if row['needed_at_most'] is not None:
            row['default_cap_enough'] = default_cap >= row['needed_at_most']
        elif row['needed_above'] is not None:
            row['default_cap_enough'] = None if default_cap > row['needed_above'] else False
        rows.append(row)
        log(f'numItermax n={n}: {result["status"]} needed in '
            f'({row["needed_above"]}, {row["needed_at_most"]}]')
    return rows


def table_numitermax(rows) -> str:
    lines = ['| N | ot.emd default (1e5) | solve_assignment(num_iter_max=1e5) | needed numItermax'
             ' | default cap 50·N² | enough | full solve (s) |',
             '|---|---|---|---|---|---|---|']
    for r in rows:
        first = r['attempts'][0] if r['attempts'] else None
        default = '–' if first is None else ('optimal' if first['result_code'] == 1 else
                                             f'stops early ({first["warning"]})')
        raises = {True: 'raises AssignmentError', False: 'returned', None: '–'}[
            r['solve_assignment_raises']]
        low, high = r['needed_above'], r['needed_at_most']
        needed = (f'({low:.0e}, {high:.0e}]' if high is not None and low is not None
                  else f'≤ {high:.0e}' if high is not None
                  else f'> {low:.0e} ({r["status"]})' if low is not None else r['status'])
        solve = next((a['seconds'] for a in r['attempts'] if a['result_code'] == 1), None)
        enough = {True: 'yes', False: 'NO', None: 'unknown'}[r.get('default_cap_enough')]
        lines.append(f'| {r["n"]} | {default} | {raises} | {needed} | '
                     f'{r["solve_assignment_default_cap"]:.1e} | {enough} | {_fmt(solve)} |')
    return '\n'.join(lines)


def meta() -> dict:
    import numpy
    import ot
    import scipy
    from threadpoolctl import threadpool_info
    return dict(python=platform.python_version(), machine=platform.machine(),
                cpu_count=os.cpu_count(), numpy=numpy.__version__, scipy=scipy.__version__,
                pot=ot.__version__, openblas_coretype=os.environ.get('OPENBLAS_CORETYPE'),
                threadpool_info=threadpool_info(), loadavg_start=os.getloadavg(),
                memory_limit_gb=MEMORY_LIMIT_BYTES / 2**30)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=None,
                        help='n = m for the plan benchmark (default 100 1000 5000 10000)')
    parser.add_argument('--models', nargs='+', choices=MODELS, default=list(MODELS))
    parser.add_argument('--backends', nargs='+', choices=BACKENDS, default=list(BACKENDS))
    parser.add_argument('--mode', choices=('digital', 'continuous'), default='digital',
                        help='pricing design (the cost-matrix algebra is the same)')
    parser.add_argument('--quick', action='store_true',
                        help='small sizes only (a smoke run, about a minute)')
    parser.add_argument('--timeout', type=float, default=300.0, help='per plan case (s)')
    parser.add_argument('--sparse-sizes', type=int, nargs='+', default=None,
                        help='n = m for the sparse section (default 100 1000 10000 100000)')
    parser.add_argument('--sparse-start', nargs='+', choices=SPARSE_STARTS, default=['auto'],
                        help="the sparse solver's first column duals (one case per start)")
    parser.add_argument('--pricing-threads', type=int, default=1,
                        help="threads of the sparse solver's pricing pass")
    parser.add_argument('--sections', nargs='+',
                        choices=('plan', 'write', 'naive', 'threads', 'numitermax',
                                 'reduce', 'sparse'),
                        default=['plan', 'write', 'naive', 'threads', 'numitermax', 'sparse'],
                        help='reduce (the solve with and without row/column reduction, '
                             'n = 1000 and 5000) runs only when named')
    parser.add_argument('--blas-threads', type=int, default=1,
                        help='OpenBLAS threads in the plan, write, naive and numItermax '
                             'cases (default 1, as in the study workers)')
    parser.add_argument('--out', default=str(HERE / 'results' / 'plan.json'))
    parser.add_argument('--dense-rows', default=None,
                        help='a plan.json whose plan section (the dense solvers) the scaling '
                             'figure also draws, when this run has no plan section')
    parser.add_argument('--case', help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.case:
        run_case(json.loads(args.case))
        return 0

    BLAS_THREADS['value'] = args.blas_threads
    sizes = args.sizes or ([100, 1000] if args.quick else [100, 1000, 5000, 10000])
    naive_sizes = [10, 20] if args.quick else [30, 40, 50]
    numitermax_sizes = [2000] if args.quick else [1000, 2000, 5000, 10000]
    timeout = 60.0 if args.quick else args.timeout
    started = time.perf_counter()

    def log(message):
        print(f'[{time.perf_counter() - started:7.1f} s] {message}', file=sys.stderr,
              flush=True)

    report = dict(meta=meta(), args=dict(sizes=sizes, models=args.models,
                                         backends=args.backends, mode=args.mode,
                                         quick=args.quick, timeout_s=timeout,
                                         blas_threads=args.blas_threads))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tables = []

    def save():
        report['wall_s'] = time.perf_counter() - started
        out.write_text(json.dumps(report, indent=2))

    if 'plan' in args.sections:
        report['plan'] = bench_plans(sizes, args.models, args.backends, args.mode, timeout,
                                     log)
        tables.append(('Plan time (make_plan, dyn)', table_plans(report['plan'])))
        save()
    if 'write' in args.sections:
        report['write_bound'] = bench_write(sizes, report.get('plan', []), timeout, log)
        tables.append(('Cost-matrix build vs writing n·m float64 once',
                       table_write(report['write_bound'])))
        save()
    if 'naive' in args.sections:
        report['naive'] = bench_naive(naive_sizes, args.models, 4 * timeout, log)
        tables.append(('Per-pair vs shared Riccati', table_naive(report['naive'])))
        save()
    if 'threads' in args.sections:
        report['threads'] = bench_threads(3 if args.quick else 4, timeout, log)
        tables.append(('OpenBLAS threads (threadpoolctl)', table_threads(report['threads'])))
        save()
    if 'numitermax' in args.sections:
        report['numitermax'] = bench_numitermax(numitermax_sizes, 2 * timeout, log)
        tables.append(('POT numItermax', table_numitermax(report['numitermax'])))
        save()
    if 'sparse' in args.sections:
        sparse_sizes = args.sparse_sizes or ([100, 1000] if args.quick
                                             else [100, 1000, 10000, 100000])
        report['sparse'] = bench_sparse(sparse_sizes, args.models, args.mode, timeout, log,
                                        args.sparse_start, args.pricing_threads)
        tables.append(('Certified sparse plan (factors + solve)',
                       table_sparse(report['sparse'])))
        save()
        drawn = report
        if 'plan' not in report and args.dense_rows:
            drawn = dict(report, plan=json.loads(Path(args.dense_rows).read_text())['plan'])
        if len(sparse_sizes) > 1:        # a single-size comparison leaves the figure alone
            figure_scaling(drawn, out.parent / 'plan_scaling.png')
    if 'reduce' in args.sections:
        report['reduce'] = bench_reduce([1000] if args.quick else [1000, 5000], args.models,
                                        args.backends, timeout, log)
        tables.append(('Row/column reduction before the solve', table_reduce(report['reduce'])))
        save()
    report['loadavg_end'] = os.getloadavg()
    save()
    for title, table in tables:
        print(f'\n### {title}\n\n{table}')
    print(f'\nwrote {out} ({report["wall_s"]:.0f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
