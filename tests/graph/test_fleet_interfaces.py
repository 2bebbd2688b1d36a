# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A fleet the nodes cannot run makes the real assignment node exit 2, naming the fields."""

import subprocess
import sys

import pytest
import yaml

from ..unit.test_fleet_interfaces import _fleet


@pytest.mark.parametrize('agent, names', [
    ({'command_topic': 'cf2/odom'}, ['agents[cf1].command_topic', 'agents[cf2].state_topic']),
    ({'min_command_rate': 2}, ['agents[cf1].min_command_rate = 2.0', 'not run', 'yet']),
])
def test_the_assignment_node_exits_2_on_such_a_fleet(tmp_path, domain_id, monkeypatch,
                                                     agent, names):
    """The clash of the issue killed the node with RCLError (exit 1); now exit 2, both named."""
    path = tmp_path / 'fleet.yaml'
    path.write_text(yaml.safe_dump(_fleet(**agent)))
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    proc = subprocess.run([sys.executable, '-m', 'dot_assign_ros.nodes.assignment_node',
                           '--ros-args', '-p', f'fleet:={path}', '-p', 'timing:=live'],
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stderr.startswith('assignment_node: '), proc.stderr
    for name in names:
        assert name in proc.stderr, (name, proc.stderr)
