# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The example fleet files (``dot_assign_ros/fleets/``): they load, and say what they are.

One file per kind of vehicle of issue 23 (README "Task your own robots"). Each loads with
the fleet loader; the topics, types and QoS its header comment and README's table name are
the ones the loaded fleet uses; the mocap file's model is the velocity vehicle with lag
that ``tests/graph/test_vehicles.py`` flies.
"""

from pathlib import Path
import re

from dot_assign_ros.core import command_types, frames
from dot_assign_ros.core.fleet import load_fleet
from dot_assign_ros.core.models import get_model
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
FLEETS = ROOT / 'dot_assign_ros' / 'fleets'
FILES = {'mocap_velocity_drones.yaml': ('geometry_msgs/msg/PoseStamped',
                                        command_types.TWIST_STAMPED, frames.ENU),
         'setpoint_flight_stack.yaml': ('nav_msgs/msg/Odometry',
                                        command_types.MULTI_DOF_TRAJECTORY, frames.ENU),
         'px4_ned.yaml': ('nav_msgs/msg/Odometry', command_types.MULTI_DOF_TRAJECTORY,
                          frames.NED)}
#: A header line: ``#   state  /topic  pkg/msg/Type  read BEST_EFFORT, VOLATILE, depth 1``.
HEADER = re.compile(r'^#\s+(state|cmd)\s+/(\S+)\s+(\S+)\s+(read|sent) (.+)$', re.M)
QOS = {'state': 'read BEST_EFFORT, VOLATILE, depth 1',
       'cmd': 'sent RELIABLE, VOLATILE, depth 10'}


def test_every_fleet_file_is_listed():
    assert sorted(p.name for p in FLEETS.glob('*.yaml')) == sorted(FILES)


@pytest.mark.parametrize('name', sorted(FILES))
def test_each_fleet_file_loads_with_its_stated_interfaces(name):
    state_type, command_type, frame = FILES[name]
    fleet = load_fleet(FLEETS / name)
    assert fleet.frame == frame
    assert {a.state_type for a in fleet.agents} == {state_type}, name
    assert {a.command_type for a in fleet.agents} == {command_type}, name
    header = {kind: (topic, msg_type, f'{way} {qos}')
              for kind, topic, msg_type, way, qos in HEADER.findall((FLEETS / name).read_text())}
    first = fleet.agents[0]
    assert header == {'state': (first.state_topic, state_type, QOS['state']),
                      'cmd': (first.command_topic, command_type, QOS['cmd'])}, header


def test_the_readme_table_names_each_files_topics_and_types():
    readme = (ROOT / 'README.md').read_text()
    for name, (state_type, command_type, _) in FILES.items():
        rows = [line for line in readme.splitlines()
                if line.startswith('|') and f'fleets/{name}' in line]
        assert len(rows) == 1, (name, rows)
        first = load_fleet(FLEETS / name).agents[0]
        for text in (first.state_topic, first.command_topic, state_type.split('/')[-1],
                     command_type.split('/')[-1]):
            assert f'`{text}' in rows[0], (name, text, rows[0])


def test_the_mocap_model_is_the_velocity_vehicle_with_lag():
    """p' = v, v' = (v_cmd − v)/τ with τ = 0.1 s: the world test_vehicles flies."""
    tau = 0.1
    model = load_fleet(FLEETS / 'mocap_velocity_drones.yaml').models['velocity_drone']
    zero, eye = np.zeros((3, 3)), np.eye(3)
    assert np.array_equal(model.A, np.block([[zero, eye], [zero, -eye / tau]]))
    assert np.array_equal(model.B, np.vstack([zero, eye / tau]))
    assert model.input_kind == 'velocity'


def test_the_ned_goals_are_read_as_ned():
    fleet = load_fleet(FLEETS / 'px4_ned.yaml')
    # NED (3, 1, -2): north 3, east 1, 2 m up, i.e. ENU (1, 3, 2).
    assert np.array_equal(fleet.targets[0].goal, [1.0, 3.0, 2.0, 0.0, 0.0, 0.0])
    assert fleet.models[fleet.agents[0].model].A.shape == get_model('double_integrator').A.shape
