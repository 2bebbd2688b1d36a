# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A node started with a bad parameter exits 2 at once, naming the parameter and the value."""

import math

from dot_assign_ros.core.scenario import MAX_ENTITIES
import pytest

from ..unit.test_cli_errors import _corrupt, _run, _set, FAST


NODE_CASES = [
    ('sim_node', ['-p', 'scenario:={bad}'], ['agent_states[1][2]', 'nan']),
    ('sim_node', ['-p', 'scenario:=/nonexistent/scenario.yaml'],
     ['/nonexistent/scenario.yaml']),
    ('sim_node', ['-p', 'scenario:=nope'], ["'nope'"]),
    ('sim_node', ['-p', 'agents:=5000'], ['agents = 5000', f'limit of {MAX_ENTITIES}']),
    ('sim_node', ['-p', 'agents:=2', '-p', 'command_timeout:=0.0'],
     ['command_timeout', '0.0']),
    ('sim_node', ['-p', 'agents:=2', '-p', 'timing:=live', '-p', 'command_timing:=soon'],
     ['command_timing', "('arrival', 'stamp')", "'soon'"]),
    ('sim_node', ['-p', 'agents:=2', '-p', 'timing:=live', '-p', 'world_lag:=-0.1'],
     ['world_lag', '-0.1']),
    ('assignment_node', ['-p', 'scenario:={bad}'], ['agent_states[1][2]', 'nan']),
    ('assignment_node', ['-p', 'agents:=2', '-p', 'policy:=greedy'], ['policy', "'greedy'"]),
    ('controller_node', ['-p', 'scenario:={bad}'], ['agent_states[1][2]', 'nan']),
    # From the schema's validator, and from rclpy's type check (its ParameterException).
    ('markers_node', ['-p', 'agents:=2', '-p', 'marker_rate:=0.0'],
     ['parameter marker_rate must be finite and > 0, got 0.0']),
    ('assignment_node', ['-p', 'agents:=2', '-p', 'backend:=cplex'], ['backend', "'cplex'"]),
    ('markers_node', ['-p', 'agents:=2', '-p', 'marker_rate:=5'], ["'marker_rate'", "'5'"]),
]


@pytest.mark.parametrize('node,params,names', NODE_CASES,
                         ids=[f'{c[0]} {" ".join(c[1][1::2])}' for c in NODE_CASES])
def test_node_with_a_bad_parameter_exits_2(tmp_path, domain_id, monkeypatch, node, params,
                                           names):
    bad = _corrupt(tmp_path / 'bad.yaml', lambda d: _set(d, ['agent_states', 1, 2], math.nan))
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    module = 'dot_assign_ros.sim_node' if node == 'sim_node' else f'dot_assign_ros.nodes.{node}'
    argv = [module, '--ros-args']
    argv += [p.format(bad=bad) for p in params]
    if node == 'controller_node':
        argv += ['-r', '__ns:=/agent_0']
    proc, took = _run(argv)
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert proc.stderr.startswith(f'{node}: '), proc.stderr
    for name in names:
        assert name in proc.stderr, (name, proc.stderr)
    assert took < 2 * FAST, took
