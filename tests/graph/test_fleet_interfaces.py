# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A fleet the nodes cannot run makes the real nodes exit 2, naming the fields."""

import subprocess
import sys

import pytest
import yaml

from ..unit.test_fleet_interfaces import _fleet

TWIST = 'geometry_msgs/msg/TwistStamped'


@pytest.mark.parametrize('agent, names', [
    ({'command_topic': 'cf2/odom'}, ['agents[cf1].command_topic', 'agents[cf2].state_topic']),
    # Poses of a model with attitudes, in either frame: a quadcopter on poses diverged.
    ({'model': 'quadcopter', 'state_type': 'geometry_msgs/msg/PoseStamped', 'frame': 'ned'},
     ["agents[0].state_type = 'geometry_msgs/msg/PoseStamped': model 'quadcopter' has "
      'roll and pitch states (theta,phi)']),
    ({'model': 'quadcopter', 'state_type': 'geometry_msgs/msg/PoseStamped'},
     ["agents[0].state_type = 'geometry_msgs/msg/PoseStamped': model 'quadcopter' has "
      'roll and pitch states (theta,phi)', 'nav_msgs/msg/Odometry']),
    # An unknown command type, and one that cannot carry the model's inputs: both named.
    ({'command_type': 'foo_msgs/msg/Nope'},
     ["agents[0].command_type = 'foo_msgs/msg/Nope' is neither a built-in", TWIST,
      'dot_assign_ros.command_adapters']),
    ({'command_type': TWIST},
     [f"agents[0].command_type = '{TWIST}' cannot carry the inputs of agents[0].model = "
      "'double_integrator'", 'acceleration inputs ax,ay,az']),
])
@pytest.mark.parametrize('node', ['assignment_node', 'controller_node'])
def test_the_nodes_exit_2_on_such_a_fleet(tmp_path, domain_id, monkeypatch, agent, names, node):
    """The clash of the issue killed the node with RCLError (exit 1); now exit 2, both named."""
    path = tmp_path / 'fleet.yaml'
    agent = dict(agent)
    frame = agent.pop('frame', None)                   # a fleet field
    fleet = _fleet(**agent)
    if frame:
        fleet['frame'] = frame
    path.write_text(yaml.safe_dump(fleet))
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    proc = subprocess.run([sys.executable, '-m', f'dot_assign_ros.nodes.{node}',
                           '--ros-args', '-r', '__ns:=/cf1', '-p', f'fleet:={path}',
                           '-p', 'timing:=live'],
                          capture_output=True, text=True, timeout=120, stdin=subprocess.DEVNULL)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert proc.stderr.startswith(f'{node}: '), proc.stderr
    for name in names:
        assert name in proc.stderr, (name, proc.stderr)
