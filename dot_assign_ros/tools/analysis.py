# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

r"""Analysis of a recorded run from its bag alone (rosbags and the core; no rclpy).

``dot-assign analyze BAG [BAG ...] [--out DIR] [--json]``, or
:func:`analyze_bag` / :func:`analyze_bags` from Python.

What is read from where
-----------------------
* the models and control period: ``/sim/scenario`` (the sim's scenario YAML,
  latched). A bag without it falls back to built-in models recognised by the
  state names (``/<entity>/state`` JointState names, or Odometry only → the
  double integrator) and the ``/clock`` spacing; that assumes built-in
  parameters and says so in :attr:`BagAnalysis.notes`;
* states x_k, y_k: ``/<entity>/odom`` (models Odometry holds exactly) or
  ``/<entity>/state``, by ``header.stamp``; goals: ``/<target>/goal``;
* commands u_k: ``/<agent>/cmd``, by ``header.stamp``; a command missing from
  the bag is solved from the agent's next state, x_{k+1} = Φ x_k + Γ u_k (exact
  to rounding; said in :attr:`BagAnalysis.notes`);
* the plan the world ran from step k on: ``/sim/active_plan``, stamped when the
  sim adopted it (fallback, older bags: ``/plan`` with the sim's rule, the newest
  plan with time ≤ t_k < valid_until);
* captures, losses, removals, appearances: ``/sim/captures``;
* the live result, for comparison: ``/sim/summary``.

What is computed
----------------
The recorded run is driven through the core's one run loop (:func:`core.replay.replay`:
a :class:`~.core.run_loop.RunLoop` over a :class:`~.core.replay.RecordedWorld` that takes
the recorded state of each step instead of integrating), so its rules are the loop's:
each agent's cumulative cost with the core's exact digital interval cost, exactly as
:meth:`World.step` accrues it (:meth:`World.accrue`): for every step k and every active
agent i whose assigned target j is active,

.. math::  c_i \mathrel{+}= [\tilde z_k; u_k]^\top W [\tilde z_k; u_k],\quad
           \tilde z_k = [x_k - g_j;\ y_k - g_j]

(:meth:`DigitalLQT.interval_cost`); the adopted plans through :meth:`RunLoop.adopt`
(switches over the agents still active, the assignment compute time: Σ of the adopted
plans' cost-matrix + solve times), the recorded captures, losses, removals and
appearances through the loop's verbs, the separation the world observes (over the agents
recorded at each step), and the predicted optimum, planned once from the step-0 states.

If a step lacks a state, command or plan it needs (a recorder killed mid-run),
the costs stop there: :attr:`BagAnalysis.complete` is False and
:attr:`BagAnalysis.steps_analyzed` says how far they go.

Figures (PNG, :mod:`dot_assign_ros.figures`): ``cumulative_cost.png`` (swarm
cost over time normalised by the predicted optimum), ``trajectories_3d.png``
and ``trajectories_xy.png``. Over several bags (a dyn and an emd bag of one
scenario) every figure draws all of them, and the table has one column each.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
import json
import math
from pathlib import Path
import sys
import tempfile

import numpy as np

from .bag_reading import AnalysisError, read_bag, read_scenario_yaml, Recorded, Setup, state_topic
from .. import bag_io
from ..core.kinds import EventKind, Mode
from ..core.lqt import zoh_discretize
from ..core.planning import Pricing
from ..core.replay import Recording, replay
from ..core.run import PlanLedger
from ..core.scenario import agent_name, ScenarioError, target_name

__all__ = ['AnalysisError', 'BagAnalysis', 'analyze_bag', 'analyze_bags', 'comparison_table',
           'write_figures', 'main']


LABELS = {'dyn': 'Dyn', 'emd': 'EMD'}


@dataclass
class BagAnalysis:
    """What a bag says about its run.

    Attributes
    ----------
    path : str
        The bag analysed (``recovered_from`` names the original if it had to be
        recovered first).
    policy : str
        'dyn' or 'emd' (from the plans).
    times : array (K + 1,)
        Step times t_k = k h (s).
    agent_costs : array (K + 1, n)
        Each agent's cumulative cost up to t_k; NaN after ``steps_analyzed``.
    agent_trajectories, target_trajectories : arrays (K + 1, n | m, d)
        Recorded states, NaN where an entity was inactive or not recorded.
    total_cost : float
        Σ of the agents' costs at ``steps_analyzed``.
    switches, plans, captures : int
    assignment_time : float
        Σ compute time (s) of the plans the world adopted.
    predicted_optimum : float
        Σ C[i, σ*(i)] of the optimal plan from the step-0 states.
    summary : RunSummary or None
        The live ``sim/summary``, None if absent.
    replayed : RunSummary or None
        The summary of the run loop the bag was replayed through
        (:meth:`~.core.run_loop.RunLoop.summary`; its costs stop where the analysis's do).
    min_separation : float
        Closest approach (m) of two recorded agents over the steps they were active
        (the replayed world's :class:`~.core.separation.SeparationMonitor`).
    separation_violations : int
        Approaches closer than the scenario's ``safety_radius``.
    namespace : str
        The graph namespace the bag's topics are under ('' for the root).
    """

    path: str
    scenario: str
    policy: str
    storage: str
    control_period: float
    num_steps: int
    steps_analyzed: int
    complete: bool
    times: np.ndarray
    agent_costs: np.ndarray
    agent_trajectories: np.ndarray
    target_trajectories: np.ndarray
    position_indices: tuple
    total_cost: float
    switches: int
    plans: int
    plans_published: int
    captures: int
    capture_list: list
    assignment_time: float
    predicted_optimum: float
    final_assignment: dict
    message_counts: dict
    summary: object = None
    replayed: object = None
    min_separation: float = math.nan
    separation_violations: int = 0
    namespace: str = ''
    recovered_from: str = ''
    scenario_source: str = '/sim/scenario'
    notes: list = field(default_factory=list)
    figures: dict = field(default_factory=dict)

    @property
    def label(self) -> str:
        return LABELS.get(self.policy, self.policy)

    @property
    def final_costs(self) -> np.ndarray:
        """Each agent's cost at ``steps_analyzed`` (n,)."""
        return self.agent_costs[self.steps_analyzed]

    def live_differences(self) -> dict:
        """Analysis minus live summary: relative cost errors and count differences.

        Empty when the bag has no ``/sim/summary``.
        """
        s = self.summary
        if s is None:
            return {}
        live_agents = np.asarray(s.agent_costs, dtype=float)
        out = {'total_cost': _relative(self.total_cost, s.total_cost),
               'switches': self.switches - s.switches,
               'plans': self.plans - s.plans,
               'captures': self.captures - len(s.captures),
               'assignment_time': _relative(self.assignment_time, s.assignment_time),
               'min_separation': self.min_separation - s.min_separation,
               'separation_violations': self.separation_violations - s.separation_violations}
        if live_agents.shape == self.final_costs.shape:
            out['agent_costs'] = max((_relative(a, b) for a, b in
                                      zip(self.final_costs, live_agents)), default=0.0)
        return out

    def as_dict(self) -> dict:
        """JSON-ready headline numbers (no arrays but the final per-agent costs)."""
        return {
            'path': self.path, 'recovered_from': self.recovered_from,
            'scenario': self.scenario, 'scenario_source': self.scenario_source,
            'policy': self.policy, 'storage': self.storage,
            'control_period': self.control_period, 'num_steps': self.num_steps,
            'steps_analyzed': self.steps_analyzed, 'complete': self.complete,
            'agents': int(self.agent_costs.shape[1]),
            'targets': int(self.target_trajectories.shape[1]),
            'total_cost': self.total_cost, 'agent_costs': self.final_costs.tolist(),
            'predicted_optimum': self.predicted_optimum,
            'total_over_optimum': self.total_cost / self.predicted_optimum
            if self.predicted_optimum else float('nan'),
            'switches': self.switches, 'plans': self.plans,
            'plans_published': self.plans_published, 'captures': self.captures,
            'capture_list': self.capture_list, 'assignment_time': self.assignment_time,
            'final_assignment': {str(k): v for k, v in self.final_assignment.items()},
            'message_counts': self.message_counts,
            'min_separation': self.min_separation,
            'separation_violations': self.separation_violations,
            'namespace': self.namespace,
            'live_summary': self.summary.as_dict() if self.summary is not None else {},
            'live_differences': self.live_differences(),
            'notes': list(self.notes), 'figures': dict(self.figures),
        }


def _relative(a: float, b: float) -> float:
    scale = max(abs(a), abs(b))
    return 0.0 if scale == 0 else abs(a - b) / scale


def _adopted_plans(rec: Recorded, period: float) -> list:
    """The plans the world adopted, each once, with the step it adopted each at, in order."""
    if rec.adopted:
        adopted = sorted(rec.adopted, key=lambda a: (a[0], a[1].time, a[1].plan_id))
        unique, seen = [], set()
        for step, plan in adopted:
            if plan.plan_id not in seen:
                seen.add(plan.plan_id)
                unique.append((step, plan))
        return unique
    # No sim/active_plan: the sim's rule (the core's PlanLedger) over every plan on plan.
    ledger = PlanLedger()
    for plan in rec.plans:
        ledger.receive(plan)
    order, last = [], None
    for k in range(int(round(max([p.time for p in rec.plans] or [0]) / period)) + 1):
        found = ledger.in_force(k * period)
        plan = None if found is None else found[0]
        if plan is not None and (last is None or plan.plan_id != last.plan_id):
            order.append((k, plan))
            last = plan
    return order


def _analyze(path: Path, storage: str, setup: Setup, rec: Recorded) -> BagAnalysis:
    sc_models = setup.models
    n, m = setup.num_agents, setup.num_targets
    K, h = setup.num_steps, setup.control_period
    # Rows zero-padded to each side's widest model (a mixed swarm), as the simulator's.
    d_agent = max(sc_models[name].state_dim for name in setup.agent_models)
    d_target = max(sc_models[name].state_dim for name in setup.target_models)
    pricing = Pricing(sc_models, Mode.DIGITAL, h)
    adopted = _adopted_plans(rec, h)
    if not adopted:
        raise AnalysisError(f'{path}: no plan in the bag (/sim/active_plan or /plan)')

    def topic(entity, model_name):
        return state_topic(rec.namespace, entity, sc_models[model_name])
    agent_states = [rec.states.get(topic(agent_name(i), name), {})
                    for i, name in enumerate(setup.agent_models)]
    target_states = [rec.states.get(topic(target_name(j), name), {})
                     for j, name in enumerate(setup.target_models)]
    goals = {}
    for j in range(m):
        if j in rec.goals:
            goals[j] = rec.goals[j]
        elif setup.goals is not None:
            goals[j] = setup.goals[j]

    times = np.arange(K + 1) * h
    agent_traj = np.full((K + 1, n, d_agent), np.nan)
    target_traj = np.full((K + 1, m, d_target), np.nan)
    for trajectory, table in ((agent_traj, agent_states), (target_traj, target_states)):
        for index, states in enumerate(table):
            for step, state in states.items():
                if 0 <= step <= K:
                    trajectory[step, index] = 0.0
                    trajectory[step, index, :len(state)] = state

    commands = {i: dict(rec.commands.get(i, {})) for i in range(n)}
    zoh = {name: zoh_discretize(sc_models[name], h) for name in set(setup.agent_models)}
    reconstructed = 0

    def command(i, k):
        """u_k of agent i: recorded, else solved from x_{k+1} = Φ x_k + Γ u_k."""
        nonlocal reconstructed
        u = commands[i].get(k)
        x0, x1 = agent_states[i].get(k), agent_states[i].get(k + 1)
        if u is None and x0 is not None and x1 is not None:
            Phi, Gamma = zoh[setup.agent_models[i]]
            if np.linalg.matrix_rank(Gamma) == Gamma.shape[1]:
                u = np.linalg.lstsq(Gamma, x1 - Phi @ x0, rcond=None)[0]
                commands[i][k] = u
                reconstructed += 1
        return u

    # The run's rules (plans adopted, events, costs, separation, the optimum, the summary)
    # are the core's RunLoop's, driven over the recorded states.
    result = replay(setup, Recording(agent_states, target_states, goals, adopted, rec.events),
                    K, command, pricing=pricing)
    summary = result.loop.summary()
    cumulative, steps_analyzed = result.agent_costs, result.steps_analyzed
    notes = list(setup.notes)
    if result.missing:
        k = steps_analyzed
        notes.append(f'step {k} (t = {k * h!r} s) lacks {", ".join(result.missing)}: costs '
                     'stop there')
    if reconstructed:
        notes.append(f'{reconstructed} command(s) missing from the bag were solved from '
                     'consecutive states (x_{k+1} = Φ x_k + Γ u_k; exact to rounding)')
    captures = [e for e in rec.events if e.kind == EventKind.CAPTURED]
    if rec.clock_ns and len(rec.clock_ns) > 1:
        spacing = float(np.median(np.diff(np.array(sorted(rec.clock_ns), dtype=np.int64))))
        if abs(spacing / 1e9 - h) > 1e-9:
            notes.append(f'/clock spacing {spacing / 1e9!r} s differs from the control '
                         f'period {h!r} s')
    positions = sc_models[setup.agent_models[0]].position_indices
    return BagAnalysis(
        path=str(path), scenario=setup.name, policy=adopted[0][1].policy, storage=storage,
        control_period=h, num_steps=K, steps_analyzed=steps_analyzed,
        complete=steps_analyzed == K, times=times, agent_costs=cumulative,
        agent_trajectories=agent_traj, target_trajectories=target_traj,
        position_indices=tuple(positions),
        total_cost=summary.total_cost, switches=summary.switches,
        plans=summary.plans, plans_published=len({p.plan_id for p in rec.plans}),
        captures=len(captures),
        capture_list=[{'time': e.time, 'agent': e.agent, 'target': e.target}
                      for e in captures],
        assignment_time=summary.assignment_time,
        predicted_optimum=summary.predicted_optimum,
        final_assignment=result.final_assignment,
        message_counts=rec.counts, summary=rec.summary, replayed=summary,
        namespace=rec.namespace,
        min_separation=summary.min_separation,
        separation_violations=summary.separation_violations,
        scenario_source=setup.source, notes=notes)


def analyze_bag(path, out_dir=None) -> BagAnalysis:
    """Analyse one bag (see module docstring).

    With ``out_dir``, also write its figures and ``analysis.json`` there.

    A bag that does not open as is (its recorder was killed) is first recovered into
    a temporary copy (:func:`bag_io.recover_bag`); ``recovered_from`` then says so.
    """
    from rosbags.highlevel import AnyReaderError
    from rosbags.rosbag2 import ReaderError
    path = Path(path)
    if not path.is_dir():
        raise AnalysisError(f'{str(path)!r} is not a bag directory')
    _, storage = bag_io.storage_file(path)
    with tempfile.TemporaryDirectory(prefix='dot-assign-bag-') as scratch:
        source, recovered_from = path, ''
        try:
            if not bag_io.bag_is_complete(path):
                raise bag_io.BagError('incomplete')
            text, namespace = read_scenario_yaml(path)
        except (bag_io.BagError, AnyReaderError, ReaderError, OSError):
            source = bag_io.recover_bag(path, Path(scratch) / path.name)
            recovered_from = str(path)
            text, namespace = read_scenario_yaml(source)
        setup, rec = read_bag(source, text, namespace)
        result = _analyze(path, storage, setup, rec)
    result.recovered_from = recovered_from
    if recovered_from:
        result.notes.insert(0, 'the bag did not open as is (its recorder died); analysed '
                               'what recover_bag could read')
    if out_dir is not None:
        write_figures([result], out_dir)
        _write_json([result], Path(out_dir) / 'analysis.json')
    return result


def analyze_bags(paths, out_dir=None) -> list:
    """Analyse several bags (e.g. a dyn and an emd bag of one scenario).

    With ``out_dir``, draw them on shared figures and write ``analysis.json``.
    """
    results = [analyze_bag(p) for p in paths]
    if out_dir is not None:
        write_figures(results, out_dir)
        _write_json(results, Path(out_dir) / 'analysis.json')
    return results


def _labels(results) -> list:
    labels = [r.label for r in results]
    if len(set(labels)) != len(labels):
        labels = [f'{r.label} ({Path(r.path).name})' for r in results]
    return labels


def write_figures(results, out_dir, dpi: int = 100) -> dict:
    """Draw the bags together on cumulative_cost.png, trajectories_3d.png, trajectories_xy.png.

    Returns name → path and sets each result's ``figures``.
    """
    from . import figures
    out_dir = Path(out_dir)
    labels = _labels(results)
    optimum = next((r.predicted_optimum for r in results
                    if math.isfinite(r.predicted_optimum)), None)
    title = f'{results[0].scenario}: ' + ' vs '.join(labels)
    written = {}
    fig = figures.cumulative_cost_figure(
        {label: (r.times[:r.steps_analyzed + 1], r.agent_costs[:r.steps_analyzed + 1])
         for label, r in zip(labels, results)}, optimum, normalize=optimum is not None,
        title=title)
    written['cumulative_cost'] = str(figures.save_figure(fig, out_dir / 'cumulative_cost.png',
                                                         dpi))
    panels = {label: (r.agent_trajectories, r.target_trajectories)
              for label, r in zip(labels, results)}
    assignments = {label: r.final_assignment for label, r in zip(labels, results)}
    for projection in ('3d', 'xy'):
        fig = figures.trajectory_comparison_figure(
            panels, results[0].position_indices, projection, assignments,
            title=title + ('' if projection == '3d' else ', X–Y projection'))
        written[f'trajectories_{projection}'] = str(figures.save_figure(
            fig, out_dir / f'trajectories_{projection}.png', dpi))
    for r in results:
        r.figures = dict(written)
    return written


def _write_json(results, path: Path):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps([r.as_dict() for r in results], indent=2, default=_jsonable))


def _jsonable(value):
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


def _fmt(value, spec='.9g') -> str:
    if value is None:
        return '-'
    if isinstance(value, float):
        return format(value, spec)
    return str(value)


def _live(result, name: str) -> str:
    """A count of the live summary, '-' without one."""
    if result.summary is None:
        return '-'
    value = getattr(result.summary, name)
    return str(len(value) if isinstance(value, list) else value)


def comparison_table(results) -> str:
    """One column per bag: recomputed totals, the live summary's, and their differences."""
    labels = _labels(results)
    rows = [('bag', [Path(r.path).name for r in results]),
            ('scenario', [r.scenario for r in results]),
            ('storage', [r.storage + (' (recovered)' if r.recovered_from else '')
                         for r in results]),
            ('agents × targets', [f'{r.agent_costs.shape[1]} × {r.target_trajectories.shape[1]}'
                                  for r in results]),
            ('steps analysed', [f'{r.steps_analyzed} / {r.num_steps}' for r in results]),
            ('total cost', [_fmt(r.total_cost) for r in results]),
            ('live total cost', [_fmt(r.summary.total_cost) if r.summary else '-'
                                 for r in results]),
            ('relative difference', [_fmt(r.live_differences().get('total_cost'), '.2e')
                                     for r in results]),
            ('max agent rel. diff.', [_fmt(r.live_differences().get('agent_costs'), '.2e')
                                      for r in results]),
            ('predicted optimum', [_fmt(r.predicted_optimum) for r in results]),
            ('total / optimum', [_fmt(r.total_cost / r.predicted_optimum, '.6f')
                                 for r in results]),
            ('switches (live)', [f'{r.switches} ({_live(r, "switches")})'
                                 for r in results]),
            ('plans adopted (live)', [f'{r.plans} ({_live(r, "plans")})'
                                      for r in results]),
            ('captures (live)', [f'{r.captures} ({_live(r, "captures")})'
                                 for r in results]),
            ('assignment time', [f'{1e3 * r.assignment_time:.2f} ms' for r in results]),
            ('min separation (live)', [f'{_fmt(r.min_separation, ".4g")} m '
                                       f'({_live(r, "min_separation")})' for r in results]),
            ('separation violations (live)',
             [f'{r.separation_violations} ({_live(r, "separation_violations")})'
              for r in results]),
            ('messages', [str(sum(r.message_counts.values())) for r in results])]
    n = results[0].agent_costs.shape[1]
    if all(r.agent_costs.shape[1] == n for r in results) and n <= 20:
        rows += [(f'cost {agent_name(i)}', [_fmt(float(r.final_costs[i])) for r in results])
                 for i in range(n)]
    if len(results) > 1 and results[0].total_cost:
        base = results[0].total_cost
        rows.append((f'excess over {labels[0]}',
                     [f'{100 * (r.total_cost - base) / base:+.3f} %' for r in results]))
    width = max(len(k) for k, _ in rows)
    columns = [max(len(label), *(len(v[c]) for _, v in rows)) for c, label in
               enumerate(labels)]
    lines = [' ' * width + '  ' + '  '.join(f'{label:>{w}}' for label, w in
                                            zip(labels, columns))]
    for key, values in rows:
        lines.append(f'{key:<{width}}  ' + '  '.join(f'{v:>{w}}' for v, w in
                                                     zip(values, columns)))
    notes = [f'{label}: {note}' for label, r in zip(labels, results) for note in r.notes]
    return '\n'.join(lines + notes)


def main(argv=None) -> int:
    """``dot-assign analyze BAG [BAG ...] [--out DIR] [--json]``."""
    parser = argparse.ArgumentParser(
        prog='dot-assign analyze',
        description="Recompute a recorded run's costs, switches, captures and assignment "
                    'time from its bag; several bags (dyn and emd of one scenario) are '
                    'compared side by side and drawn on the same figures.')
    parser.add_argument('bags', nargs='+', metavar='BAG', help='rosbag2 directories')
    parser.add_argument('--out', metavar='DIR',
                        help='where the figures and analysis.json go (default: '
                             '<first BAG>_analysis)')
    parser.add_argument('--json', action='store_true', help='print the analysis as JSON')
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    out = Path(args.out) if args.out else Path(str(Path(args.bags[0])) + '_analysis')
    try:
        results = analyze_bags(args.bags, out)
    except (AnalysisError, bag_io.BagError, ScenarioError) as err:
        print(f'dot-assign analyze: error: {err}', file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps([r.as_dict() for r in results], indent=2, default=_jsonable))
    else:
        print(comparison_table(results))
        print('figures: ' + ', '.join(sorted(results[0].figures.values())))
    return 0


if __name__ == '__main__':
    sys.exit(main())
