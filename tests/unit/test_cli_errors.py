# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Bad input before a run: the command exits 2 at once, naming the field and the value.

Every case runs the real command line in a subprocess and checks that nothing
was started: no ``running …`` line, no log directory, and well under the time a
graph takes to come up.
"""

import copy
import math
import subprocess
import sys
import time

from dot_assign_ros.core.scenario import builtin_scenario, MAX_ENTITIES
import numpy as np
import pytest
import yaml

#: A pre-run error must come back long before any graph could start.
FAST = 10.0


def _valid() -> dict:
    return builtin_scenario('double_integrator', 2, seed=1, duration=0.2).to_dict()


def _non_stabilizable() -> dict:
    """A double integrator whose z axis no input reaches: the mode λ = 0 is uncontrollable."""
    b = np.zeros((6, 3))
    b[3, 0] = b[4, 1] = 1.0
    return {'base': 'double_integrator', 'B': b.tolist()}


def _corrupt(path, change):
    data = copy.deepcopy(_valid())
    change(data)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def _set(data, keys, value):
    for key in keys[:-1]:
        data = data[key]
    data[keys[-1]] = value


def _run(argv, timeout=60.0):
    start = time.monotonic()
    proc = subprocess.run([sys.executable, '-m', *argv], capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)
    return proc, time.monotonic() - start


# (case, change to a valid scenario dict, what stderr must name: field, then value)
SCENARIO_CASES = [
    ('ragged agent_states', lambda d: _set(d, ['agent_states', 1], d['agent_states'][1][:5]),
     ['agent_states', 'row [1] has 5 values']),
    ('agent_states of the wrong width',
     lambda d: _set(d, ['agent_states'], [row[:5] for row in d['agent_states']]),
     ['agent_states', '(2, 5)']),
    ('one target too few states', lambda d: _set(d, ['target_states'], d['target_states'][:1]),
     ['target_states', '(1, 6)']),
    ('NaN state', lambda d: _set(d, ['agent_states', 1, 2], math.nan),
     ['agent_states[1][2]', 'nan']),
    ('inf state', lambda d: _set(d, ['target_states', 0, 4], math.inf),
     ['target_states[0][4]', 'inf']),
    ('inf goal', lambda d: _set(d, ['target_goals', 1, 0], -math.inf),
     ['target_goals', '-inf']),
    ('dt = 0', lambda d: _set(d, ['control_period'], 0.0), ['control_period', '0.0']),
    ('dt < 0', lambda d: _set(d, ['control_period'], -0.02), ['control_period', '-0.02']),
    ('dt NaN', lambda d: _set(d, ['control_period'], math.nan), ['control_period', 'nan']),
    ('duration inf', lambda d: _set(d, ['duration'], math.inf), ['duration', 'inf']),
    ('unknown model name', lambda d: _set(d, ['models', 'double_integrator'], 'nope'),
     ['double_integrator', "'nope'"]),
    ('agent of an unknown model', lambda d: _set(d, ['agent_models', 1], 'nope'),
     ['agent_models[1]', "'nope'"]),
    ('non-stabilizable user model', lambda d: _set(d, ['models', 'double_integrator'],
                                                   _non_stabilizable()),
     ["'double_integrator'", 'not stabilizable', 'λ = 0']),
    ('user model R of the wrong shape',
     lambda d: _set(d, ['models', 'double_integrator'], {'base': 'double_integrator',
                                                         'R': np.eye(2).tolist()}),
     ['double_integrator.R', '(2, 2)']),
    ('user model with NaN in A',
     lambda d: _set(d, ['models', 'double_integrator'],
                    {'base': 'double_integrator', 'A': np.full((6, 6), math.nan).tolist()}),
     ['double_integrator.A', 'nan']),
    ('event at an unknown agent',
     lambda d: _set(d, ['events'], [{'time': 0.1, 'type': 'agent_removed', 'agent': 7}]),
     ['events[0].agent', '7']),
]


@pytest.mark.parametrize('change,names', [c[1:] for c in SCENARIO_CASES],
                         ids=[c[0] for c in SCENARIO_CASES])
def test_bad_scenario_file_exits_2_before_starting(tmp_path, change, names):
    bad = _corrupt(tmp_path / 'bad.yaml', change)
    logs = tmp_path / 'logs'
    proc, took = _run(['dot_assign_ros.cli', 'run', '--scenario', str(bad), '--log-dir',
                       str(logs)])
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert proc.stderr.startswith('dot-assign run: error: '), proc.stderr
    for name in names:
        assert name in proc.stderr, (name, proc.stderr)
    assert 'running' not in proc.stdout and not logs.exists(), proc.stdout
    assert took < FAST, took


def test_too_many_entities_in_a_file(tmp_path):
    data = builtin_scenario('double_integrator', MAX_ENTITIES // 2, seed=0,
                            duration=0.2).to_dict()
    for key in ('agent_models', 'agent_states'):
        data[key].append(copy.copy(data[key][0]))    # a copy: a shared one is an alias
    bad = tmp_path / 'big.yaml'
    bad.write_text(yaml.safe_dump(data))
    proc, took = _run(['dot_assign_ros.cli', 'run', '--scenario', str(bad)])
    assert proc.returncode == 2, proc.stderr
    assert f'{MAX_ENTITIES // 2 + 1} agents + {MAX_ENTITIES // 2} targets exceed the limit ' \
           f'of {MAX_ENTITIES}' in proc.stderr
    assert 'running' not in proc.stdout and took < FAST


ARGUMENT_CASES = [
    (['--agents', '5000'], ['agents = 5000', f'limit of {MAX_ENTITIES}']),
    (['--agents', '0'], ['agents', 'got 0']),
    (['--targets', '-2'], ['targets', 'got -2']),
    (['--rate', '0'], ['--rate', '0.0']),
    (['--rate', '-50'], ['--rate', '-50.0']),
    (['--rate', 'inf'], ['--rate', 'inf']),
    (['--rate', 'nan'], ['--rate', 'nan']),
    (['--duration', 'nan'], ['duration', 'nan']),
    (['--duration', '0'], ['duration', '0.0']),
    (['--capture-radius', '-1'], ['capture_radius', '-1.0']),
    (['--model', 'nope'], ['model', "'nope'"]),
    (['--processes', '0'], ['controller_processes', '0']),
    (['--command-timeout', '0'], ['command_timeout', '0.0']),
    (['--command-timeout', 'inf'], ['command_timeout', 'inf']),
    (['--timeout', '-1'], ['--timeout', '-1.0']),
    (['--domain-id', '400'], ['domain_id', '400']),
]


@pytest.mark.parametrize('args,names', ARGUMENT_CASES,
                         ids=[' '.join(c[0]) for c in ARGUMENT_CASES])
def test_bad_argument_exits_2_before_starting(tmp_path, args, names):
    logs = tmp_path / 'logs'
    proc, took = _run(['dot_assign_ros.cli', 'run', '--duration', '0.2', *args,
                       '--log-dir', str(logs)])
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    for name in names:
        assert name in proc.stderr, (name, proc.stderr)
    assert 'running' not in proc.stdout and not logs.exists(), proc.stdout
    assert took < FAST, took


def test_reference_command_refuses_the_same_input(tmp_path):
    bad = _corrupt(tmp_path / 'bad.yaml', lambda d: _set(d, ['control_period'], 0.0))
    proc, _ = _run(['dot_assign_ros.cli', 'reference', '--scenario', str(bad)])
    assert proc.returncode == 2 and 'control_period' in proc.stderr, proc.stderr
