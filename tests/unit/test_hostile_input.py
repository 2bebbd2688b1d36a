# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Hostile input from outside the project, refused before any graph starts.

Files that are not scenarios go through the real command line in a subprocess; plans that
are not assignments and input limits through the core (the nodes under hostile input:
tests/graph/test_hostile_input.py).
"""

from __future__ import annotations

import dataclasses
import math
import resource
import subprocess
import sys
import time

from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.core.scenario import (builtin_scenario, MAX_FILE_BYTES, MAX_YAML_DEPTH,
                                          Scenario, ScenarioError)
import numpy as np
import pytest
import yaml

# The bad-input run of test_faults, under a name pytest does not collect twice.

#: CPU seconds, not wall seconds, so that a loaded machine does not move them: the
#: command's whole life (the interpreter and package imports take about 2 s of CPU), and
#: the refusal itself in this thread (the files took 21 s and 37 s to load before the
#: hardening). A hang is caught by the subprocess timeout.
FAST = 15.0
LOAD_LIMIT = 2.0


def _run(argv, timeout=120.0):
    """``python -m argv``: (the finished process, the CPU seconds it used)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    proc = subprocess.run([sys.executable, '-m', *argv], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return proc, (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)


def _alias_bomb() -> str:
    """'Billion laughs': 9 levels of 9 aliases each, 9^9 strings from 342 bytes."""
    lines = ['a: &a ["lol","lol","lol","lol","lol","lol","lol","lol","lol"]']
    for previous, name in zip('abcdefgh', 'bcdefghi'):
        lines.append(f'{name}: &{name} [' + ','.join([f'*{previous}'] * 9) + ']')
    return '\n'.join(lines) + '\n'


def _many_agents(n: int) -> str:
    return ('name: big\nmodels: {double_integrator: double_integrator}\n'
            'agent_models: [' + ','.join(['double_integrator'] * n) + ']\n')


def _with(**fields) -> str:
    data = builtin_scenario('double_integrator', 2, seed=1, duration=0.2).to_dict()
    data.update(fields)
    return yaml.safe_dump(data, sort_keys=False)


# The four files, through `dot-assign run` (case, file text, what stderr must name).
HOSTILE_FILES = [
    ('deep nesting', '[' * 100_000, ['nesting depth']),
    ('alias bomb', _alias_bomb(), ['aliases are not allowed', '*a', 'line 2']),
    ('10^6 agents, 18 MB', _many_agents(10 ** 6), ['larger than the limit',
                                                   str(MAX_FILE_BYTES)]),
    ('seed abc', _with(seed='abc'), ['seed', "'abc'"]),
]

# More of the kind, read in process (Scenario.from_yaml is what the commands call).
MORE_HOSTILE_FILES = [
    ('nesting past the depth limit', '[' * (MAX_YAML_DEPTH + 1) + ']' * (MAX_YAML_DEPTH + 1),
     [f'nested deeper than {MAX_YAML_DEPTH} levels']),
    ('one alias', _with().replace('name: ', 'name: &n ', 1) + 'x: *n\n',
     ['aliases are not allowed', '*n']),
    ('seed true', _with(seed=True), ['seed', 'True']),
    ('seed -1', _with(seed=-1), ['seed', '-1']),
    ('seed 1.5', _with(seed=1.5), ['seed', '1.5']),
    ('emd_exponent true', _with(emd_exponent=True), ['emd_exponent', 'True']),
    ('name a list', _with(name=['a']), ['name', "['a']"]),
    ('agent_models a string', _with(agent_models='double_integrator'),
     ['agent_models must be a list', "'double_integrator'"]),
    ('agent_models[1] a number', _with(agent_models=['double_integrator', 7]),
     ['agent_models[1]', '7']),
    ('model name a number', _with(models={1: 'double_integrator'}),
     ['model names must be strings', '1']),
    ('events a mapping', _with(events={'time': 0.1}), ['events must be a list']),
    ('unknown event field', _with(duration=1.0, events=[
        {'time': 0.5, 'type': 'agent_removed', 'agent': 0, 'extra': 1}]),
     ['events[0]', "'extra'"]),
    ('a python tag', _with() + 'x: !!python/object/apply:os.system ["true"]\n',
     ['not valid YAML', 'python/object/apply']),
    ('just over the size limit', 'name: x\n' + '#' * MAX_FILE_BYTES + '\n',
     ['larger than the limit']),
]


@pytest.mark.parametrize('name,text,names', HOSTILE_FILES, ids=[c[0] for c in HOSTILE_FILES])
def test_hostile_scenario_file_exits_2_at_once(tmp_path, name, text, names):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(text)
    logs = tmp_path / 'logs'
    proc, took = _run(['dot_assign_ros.cli', 'run', '--scenario', str(bad), '--log-dir',
                       str(logs)])
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr[-2000:])
    assert proc.stderr.startswith('dot-assign run: error: '), proc.stderr[-2000:]
    assert 'Traceback' not in proc.stderr, proc.stderr[-2000:]
    for expected in names:
        assert expected in proc.stderr, (expected, proc.stderr)
    assert 'running' not in proc.stdout and not logs.exists(), proc.stdout
    assert took < FAST, took
    start = time.thread_time()
    with pytest.raises(ScenarioError):
        Scenario.from_yaml(bad)
    assert time.thread_time() - start < LOAD_LIMIT


@pytest.mark.parametrize('name,text,names', MORE_HOSTILE_FILES,
                         ids=[c[0] for c in MORE_HOSTILE_FILES])
def test_hostile_scenario_file_is_refused_naming_the_problem(tmp_path, name, text, names):
    bad = tmp_path / 'bad.yaml'
    bad.write_text(text)
    start = time.thread_time()
    with pytest.raises(ScenarioError) as error:
        Scenario.from_yaml(bad)
    assert time.thread_time() - start < LOAD_LIMIT
    for expected in names:
        assert expected in str(error.value), (expected, str(error.value))


def test_reference_refuses_bytes_that_are_not_utf8(tmp_path):
    bad = tmp_path / 'bad.yaml'
    bad.write_bytes(b'name: \xff\xfe\n')
    proc, took = _run(['dot_assign_ros.cli', 'reference', '--scenario', str(bad)])
    assert proc.returncode == 2 and 'not UTF-8' in proc.stderr, proc.stderr[-2000:]
    assert took < FAST, took


def test_largest_allowed_scenario_still_loads(tmp_path):
    """The limits leave room: 1000 quadcopters chasing 1000 (the entity limit) load."""
    from dot_assign_ros.core.scenario import MAX_ENTITIES, paper_quadcopter
    path = paper_quadcopter(MAX_ENTITIES // 2, MAX_ENTITIES // 2).to_yaml(tmp_path / 'q.yaml')
    assert path.stat().st_size < MAX_FILE_BYTES / 2
    assert Scenario.from_yaml(path).num_agents == MAX_ENTITIES // 2


# ------------------------------------------------------------------ plans as assignments
def _made_plan(n: int, m: int, seed: int = 0):
    from dot_assign_ros.core.planning import make_plan, PlanSide, Pricing
    sc = builtin_scenario('double_integrator', n, m, seed=seed)
    pricing = Pricing(sc.models, 'digital', sc.control_period)
    plan = make_plan(pricing, 'dyn', 0.0,
                     agents=PlanSide(range(n), sc.agent_models, sc.agent_states),
                     targets=PlanSide(range(m), sc.target_models, sc.target_states,
                                      sc.target_goals))
    return sc, plan


@pytest.mark.parametrize('n,m', [(1, 1), (3, 5), (5, 5), (7, 3), (9, 2), (4, 1)])
def test_every_plan_the_planner_makes_passes_check_plan(n, m):
    """The oracle: make_plan's assignments (n < m, n = m, n > m) are valid as they are.

    Valid whole and as each agent's part; the balanced capacities hold.
    """
    from dot_assign_ros.core.planning import check_plan
    sc, plan = _made_plan(n, m, seed=n * 10 + m)
    check_plan(plan, n, m, sc.control_period, active_agents=range(n), now=0.0)
    for i in range(n):
        part, _ = conv.msg_to_plan(conv.plan_to_msg(plan, sc.target_models, only_agent=i))
        check_plan(part, n, m, sc.control_period, only_agent=i)
    counts = np.bincount(list(plan.assignment.values()), minlength=m)
    assert counts.max() <= max(1, -(-n // m)) and (n <= m or counts.min() >= n // m)


def _changed(plan, **fields):
    return dataclasses.replace(plan, **fields)


BAD_PLANS = [
    ('two agents on one target', lambda p: _changed(p, assignment={0: 0, 1: 0, 2: 2},
                                                    unassigned_targets=[1]),
     'over_capacity', 'targets [0] [2] agents; each must take 0..1'),
    ('an agent without a target', lambda p: _changed(p, assignment={0: 0, 1: 1}),
     'uncovered_agent', 'leaves agents [2] without a target'),
    ('an active agent not covered', lambda p: _changed(p, agents=[0, 1],
                                                       assignment={0: 0, 1: 1},
                                                       unassigned_targets=[2]),
     'uncovered_agent', 'does not cover active agents [2]'),
    ('target_99', lambda p: _changed(p, assignment={**p.assignment, 0: 99}),
     'unknown_entity', 'target_99'),
    ('agent_99', lambda p: _changed(p, agents=[0, 1, 2, 99]), 'unknown_entity', '[99]'),
    ('an agent listed twice', lambda p: _changed(p, agents=[0, 1, 2, 2]),
     'inconsistent_plan', 'twice'),
    ('assigned to an unlisted target', lambda p: _changed(p, targets=[0, 1]),
     'inconsistent_plan', 'does not list'),
    ('wrong unassigned targets', lambda p: _changed(p, unassigned_targets=[0]),
     'inconsistent_plan', 'nobody takes []'),
    ('negative plan id', lambda p: _changed(p, plan_id=-1), 'bad_plan_id', 'plan_id'),
    ('time off the step grid', lambda p: _changed(p, time=0.013), 'bad_plan_time',
     'multiple of the control period'),
    ('time in the future', lambda p: _changed(p, time=1.0), 'bad_plan_time', 'after now'),
    ('time NaN', lambda p: _changed(p, time=math.nan), 'bad_plan_time', 'finite'),
    ('valid_until before time', lambda p: _changed(p, valid_until=0.0), 'bad_plan_time',
     'valid_until'),
]


@pytest.mark.parametrize('name,change,reason,text', BAD_PLANS, ids=[c[0] for c in BAD_PLANS])
def test_a_plan_that_is_not_an_assignment_is_refused(name, change, reason, text):
    from dot_assign_ros.core.planning import check_plan, PlanError
    sc, plan = _made_plan(3, 3)
    with pytest.raises(PlanError) as error:
        check_plan(change(plan), 3, 3, sc.control_period, active_agents=[0, 1, 2], now=0.5)
    assert error.value.reason == reason
    assert text in str(error.value), str(error.value)


# ------------------------------------------------------------------------- input limits
def test_declared_input_limits_clamp_commands_in_the_world():
    """The stated rule: a model may declare input_limits.

    Each command component is clamped to ±limit (saturation) where the world applies it, and
    counted.
    """
    from dot_assign_ros.core.planning import Pricing
    from dot_assign_ros.core.world import World
    data = builtin_scenario('double_integrator', 2, seed=4).to_dict()
    data['models'] = {'double_integrator': {'base': 'double_integrator',
                                            'input_limits': [10.0, 10.0, math.inf]}}
    limited = Scenario.from_dict(data)
    assert limited.models['double_integrator'].input_limits == (10.0, 10.0, math.inf)
    round_trip = Scenario.from_dict(limited.to_dict()).models['double_integrator']
    assert round_trip.input_limits == (10.0, 10.0, math.inf)
    free = builtin_scenario('double_integrator', 2, seed=4)
    u = np.array([[1e6, -3.0, -1e6], [5.0, -50.0, 2.0]])
    worlds = []
    for sc in (limited, free):
        world = World(sc, Pricing(sc.models, 'digital', sc.control_period))
        world.step(u)
        worlds.append(world)
    expected = World(free, Pricing(free.models, 'digital', free.control_period))
    expected.step(np.array([[10.0, -3.0, -1e6], [5.0, -10.0, 2.0]]))
    np.testing.assert_array_equal(worlds[0].x, expected.x)
    assert worlds[0].clamped_commands == 2 and worlds[1].clamped_commands == 0
    assert not np.array_equal(worlds[1].x, expected.x)


@pytest.mark.parametrize('limits', [[1.0, 1.0], [1.0, 0.0, 1.0], [1.0, math.nan, 1.0],
                                    ['a', 1, 1]])
def test_bad_input_limits_are_refused(limits):
    from dot_assign_ros.core.models import model_from_dict, ModelError
    with pytest.raises(ModelError, match='input_limits must be 3 numbers > 0'):
        model_from_dict('di', {'base': 'double_integrator', 'input_limits': limits})
