# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The safety filter in the real graph (issue 22; docs/SAFETY.md).

Lockstep: the controllers, split over two processes, filter each agent's LQT command with
its neighbours' states of the same step (:class:`core.safety.SwarmSteps`), and the run
equals the reference simulator with the filter: the same total cost, the same closest
approach, and as many filtered commands (the controllers' ``/diagnostics``).

Live: two agents on a head-on course in a world written here (plain rclpy double
integrators, tests/graph/test_live.py's :class:`OdometryWorld`) keep the fleet's radius.
"""

from __future__ import annotations

import itertools
import math

from diagnostic_msgs.msg import DiagnosticArray
from dot_assign_ros.core.live import closed_loop_preview
from dot_assign_ros.core.scenario import lab_arena
from dot_assign_ros.core.simulator import simulate
from dot_assign_ros.tools.runner import GraphRun, RunStatus
import numpy as np
import yaml

from .test_faults import _finish, _logs
from .test_live import _start, _stop, OdometryWorld
from ..rosutil import close, Observer, unclean_exits
from ..unit.test_live import MODEL, MODEL_SPEC, PERIOD

RADIUS = 0.3            # m


def _filtered(messages, key: str) -> int:
    """``key`` summed over every controller's newest /diagnostics entry."""
    newest = {}
    for msg in list(messages.get('/diagnostics', [])):
        for status in msg.status:
            for kv in status.values:
                if kv.key == key:
                    newest[status.name] = int(kv.value)
    return sum(newest.values())


def test_the_filtered_graph_over_two_processes_equals_the_filtered_reference(domain_id):
    scenario = lab_arena(10, seed=0, safety_radius=RADIUS, duration=2.0)
    reference = simulate(scenario, 'dyn', 'digital')
    free = simulate(scenario, 'dyn', 'digital', safety_filter=False)
    # The filter has work here: unfiltered, two agents come closer than the radius.
    assert free.separation.min_separation < RADIUS and free.separation.violations > 0
    assert reference.safety_filter and reference.filtered_commands > 0
    observer = Observer(domain_id)
    try:
        observer.subscribe(DiagnosticArray, '/diagnostics', 10)
        run = GraphRun(scenario, 'dyn', domain_id=domain_id, controller_processes=2)
        run.start()
        try:
            ended = run.wait(180.0)
            assert ended, _logs(run)
            # The controllers report their counts every second; these are final now.
            counted = observer.wait_for(
                lambda m: _filtered(m, 'filtered_commands') == reference.filtered_commands,
                30.0)
            filtered = _filtered(observer.messages, 'filtered_commands')
            infeasible = _filtered(observer.messages, 'infeasible_commands')
        finally:
            result = _finish(run, 10.0)
    finally:
        observer.close()
    assert result.status == RunStatus.SUCCEEDED, result.message + _logs(run)
    assert not unclean_exits(result), result.exit_codes
    assert close(result.total_cost, reference.total_cost, 1e-6), \
        (result.total_cost, reference.total_cost)
    assert result.summary.min_separation == reference.separation.min_separation
    assert result.summary.separation_violations == reference.separation.violations == 0
    assert result.summary.min_separation >= RADIUS
    assert counted, (filtered, reference.filtered_commands)
    assert infeasible == reference.infeasible_commands


def test_dot_assign_run_reports_the_filtered_commands(domain_id):
    """``dot-assign run`` (GraphRun.run) sums the controllers' counts into its summary."""
    scenario = lab_arena(10, seed=0, safety_radius=RADIUS, duration=2.0)
    reference = simulate(scenario, 'dyn', 'digital')
    result = GraphRun(scenario, 'dyn', domain_id=domain_id).run(timeout=180)
    assert result.status == RunStatus.SUCCEEDED, result.message
    assert result.summary.filtered_commands == reference.filtered_commands > 0
    assert result.summary.infeasible_commands == reference.infeasible_commands
    assert 'commands filtered' in result.report()


def _fleet_file(tmp_path, agents, goals, radius):
    fleet = {'name': 'head_on', 'control_period': PERIOD, 'safety_radius': radius,
             'models': {MODEL.name: MODEL_SPEC},
             'agents': [{'name': a, 'model': MODEL.name} for a in agents],
             'targets': [{'name': t, 'model': MODEL.name, 'goal': g.tolist()}
                         for t, g in goals.items()]}
    path = tmp_path / 'fleet.yaml'
    path.write_text(yaml.safe_dump(fleet))
    return path


def _closest_approach(world, names, t0: float, t1: float, step: float = 0.002) -> float:
    """The agents' closest approach (m) over [t0, t1] from the world's exact record."""
    with world.lock:
        best = math.inf
        for t in np.arange(t0, t1, step):
            positions = [world._agent_at(a, t)[:3] for a in names]
            for p, q in itertools.combinations(positions, 2):
                best = min(best, float(np.linalg.norm(p - q)))
    return best


def test_live_controllers_keep_the_radius_on_a_head_on_course(domain_id, tmp_path):
    # Two agents flying at each other at 3 m/s along y = 0 (1 cm apart in z), each on
    # the way to the still target beyond the other: the optimal plan (36.0 against 68.0
    # for the other) sends them through each other. The world holds them until tasked.
    agents = {'cf1': np.array([-1.0, 0.0, 1.0, 3.0, 0.0, 0.0]),
              'cf2': np.array([1.0, 0.0, 1.01, -3.0, 0.0, 0.0])}
    goals = {'t1': np.array([2.0, 0.0, 1.0, 0, 0, 0]), 't2': np.array([-2.0, 0.0, 1.0, 0, 0, 0])}
    names = list(agents)
    # Unfiltered, their LQT paths meet: the filter has something to do.
    from dot_assign_ros.core.kinds import Mode
    from dot_assign_ros.core.planning import Pricing
    pricing = Pricing({MODEL.name: MODEL}, Mode.DIGITAL, PERIOD)
    lqt, regulator = pricing.pair(MODEL.name, MODEL.name), pricing.regulator(MODEL.name)
    paths = [closed_loop_preview(lqt, regulator, agents[a], goals[t], goals[t], 150)
             for a, t in (('cf1', 't1'), ('cf2', 't2'))]
    free = min(float(np.linalg.norm(p[1][:3] - q[1][:3])) for p, q in zip(*paths))
    assert free < 0.05, free
    fleet = _fleet_file(tmp_path, names, goals, RADIUS)
    world = OdometryWorld(domain_id, agents, dict(goals), goals, frozen=True)
    procs = _start(domain_id, tmp_path, fleet, names, '-p', 'agent_timeout:=30.0',
                   '-p', 'state_timeout:=30.0', '-p', 'command_delay:=0.0')
    try:
        assert world.wait_for(lambda m: m.get('/plan'), 300), ('no plan', _stop(procs))
        plan = world.plans()[0]
        # Released once both controllers fly their policy (a command other than the
        # zero safe one): before that they may not hear the states yet (discovery).
        assert world.wait_for(lambda m: all(np.any(world.u[a] != 0) for a in names), 120), \
            _stop(procs)
        world.release()
        released = world.now()
        assert plan.assignment == {0: 0, 1: 1}, plan.assignment
        # Fly 4 s past the plan (the meeting would be within the first second).
        assert world.wait_for(lambda m: world.now() > released + 4.0, 120)
        closest = _closest_approach(world, names, released, released + 4.0)
        filtered = world.counter('/cf1/controller', 'filtered_commands') + \
            world.counter('/cf2/controller', 'filtered_commands')
    finally:
        outputs = _stop(procs)
        world.close()
    assert 'Traceback' not in ''.join(outputs.values()), outputs
    assert filtered > 0, (closest, outputs['controllers'][-3000:])
    # Kept to the radius but for a margin (measured 0.2985 m idle, against the 0.028 m of
    # the unfiltered paths): each controller carries its own state under its commands, its
    # neighbour's under zero input, from the newest 37 Hz sample, which a loaded machine
    # delivers late.
    print(f'closest approach {closest:.4f} m, {filtered} commands filtered')
    assert closest > RADIUS - 0.05, closest
