# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Fleet fields for real vehicles: command and state types, rates, noise, frame, topics.

Each rule at load: a good value is taken as given (or its default), a bad one is a
FleetError naming the field and the value (the nodes exit 2 on it).
"""

import pathlib
import re

from dot_assign_ros.core import command_types
from dot_assign_ros.core.fleet import (DEFAULT_MEASUREMENT_NOISE, fleet_from_dict, FleetError,
                                       load_fleet, POSE_STAMPED)
from dot_assign_ros.core.models import model_from_dict, ModelError
import numpy as np
import pytest
import yaml

#: A velocity-controlled vehicle (p' = v_cmd): what Gazebo's velocity controller flies.
VELOCITY_MODEL = {'A': [[0.0] * 3 for _ in range(3)], 'B': [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]],
                  'Q': [[1e3, 0, 0], [0, 1e3, 0], [0, 0, 1e3]],
                  'R': [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]],
                  'state_names': ['x', 'y', 'z'], 'input_names': ['vx', 'vy', 'vz'],
                  'input_kind': 'velocity'}


def _fleet(**agent):
    agent = {'name': 'cf1', 'model': 'double_integrator', **agent}
    return {'name': 'lab', 'control_period': 0.02, 'models': {'vel': VELOCITY_MODEL},
            'agents': [agent, {'name': 'cf2', 'model': 'double_integrator'}],
            'targets': [{'name': 't1', 'model': 'double_integrator',
                         'goal': [0, 0, 1, 0, 0, 0]}]}


def _refused(data, *parts):
    with pytest.raises(FleetError) as err:
        fleet_from_dict(data)
    for part in parts:
        assert part in str(err.value), str(err.value)
    return str(err.value)


def test_defaults_are_todays_interfaces():
    fleet = fleet_from_dict({**_fleet(), 'models': {'q': 'quadcopter'},
                             'agents': [{'name': 'cf1', 'model': 'double_integrator'},
                                        {'name': 'cf2', 'model': 'q'}]})
    assert [a.command_type for a in fleet.agents] == [command_types.ACCEL_STAMPED,
                                                      command_types.WRENCH_STAMPED]
    assert [a.min_command_rate for a in fleet.agents] == [0.0, 0.0]
    assert fleet.frame == 'enu' and fleet.agents[0].state_publisher == ''
    assert fleet.agents[0].measurement_noise is None     # not estimated


def test_new_fields_are_taken():
    data = _fleet(model='vel', command_type='geometry_msgs/TwistStamped', state_type=POSE_STAMPED,
                  min_command_rate=2, measurement_noise={'position': 0.003},
                  state_publisher='/mocap/vrpn')
    data['frame'] = 'ned'
    fleet = fleet_from_dict(data)
    cf1 = fleet.agents[0]
    assert cf1.command_type == command_types.TWIST_STAMPED
    assert cf1.min_command_rate == 2.0 and cf1.state_publisher == '/mocap/vrpn'
    assert cf1.measurement_noise == (0.003, DEFAULT_MEASUREMENT_NOISE['orientation'])
    assert cf1.process_noise == (0.5, 0.5, 0.5)        # 0.5 / ‖B[:, k]‖ with ‖B[:, k]‖ = 1
    assert fleet.frame == 'ned'


def test_a_fleet_wide_state_publisher_is_each_members_default():
    fleet = fleet_from_dict({**_fleet(state_publisher='/sim'), 'state_publisher': '/mocap'})
    assert [m.state_publisher for m in (*fleet.agents, *fleet.targets)] == \
        ['/sim', '/mocap', '/mocap']


def test_default_process_noise_scales_with_the_input_matrix():
    # A velocity vehicle with lag tau = 0.25 s (v' = (v_cmd - v)/tau): B's columns are 1/tau.
    lagged = {'A': np.block([[np.zeros((3, 3)), np.eye(3)],
                             [np.zeros((3, 3)), -4.0 * np.eye(3)]]).tolist(),
              'B': np.vstack([np.zeros((3, 3)), 4.0 * np.eye(3)]).tolist(),
              'Q': np.diag([1e3] * 3 + [1.0] * 3).tolist(), 'R': np.eye(3).tolist(),
              'state_names': ['x', 'y', 'z', 'vx', 'vy', 'vz'],
              'input_names': ['vx_cmd', 'vy_cmd', 'vz_cmd'], 'input_kind': 'velocity'}
    data = {**_fleet(state_type=POSE_STAMPED), 'models': {'lagged': lagged}}
    data['agents'][1].update(model='lagged', state_type=POSE_STAMPED,
                             command_type='geometry_msgs/msg/TwistStamped')
    fleet = fleet_from_dict(data)
    assert fleet.agents[0].process_noise == (0.5, 0.5, 0.5)     # B's columns are unit
    # 0.5 m/s² of acceleration noise is 0.5 · tau = 0.125 m/s of commanded velocity.
    assert fleet.agents[1].process_noise == pytest.approx((0.125, 0.125, 0.125))


@pytest.mark.parametrize('kind', ['agents', 'targets'])
@pytest.mark.parametrize('frame', ['enu', 'ned'])
def test_poses_of_a_model_with_attitudes_are_refused_naming_why(kind, frame):
    data = {**_fleet(), 'models': {'q': 'quadcopter'}, 'frame': frame}
    entry = data[kind][0]
    entry.update(model='q', state_type=POSE_STAMPED)
    if kind == 'targets':
        entry.pop('goal')
    _refused(data, f"{kind}[0].state_type = '{POSE_STAMPED}': model 'q' has roll and pitch "
             'states (theta,phi)', 'diverged when flown', 'nav_msgs/msg/Odometry')


def test_targets_may_be_pose_only():
    data = _fleet()
    data['targets'][0].update(state_type='geometry_msgs/msg/PoseStamped',
                              process_noise=[0.1, 0.2, 0.3])
    target = fleet_from_dict(data).targets[0]
    assert target.state_type == POSE_STAMPED and target.process_noise == (0.1, 0.2, 0.3)


def test_the_clash_of_the_issue_names_both_fields(tmp_path):
    """cf1's command topic is cf2's state topic: refused at load, not an RCLError later."""
    path = tmp_path / 'fleet.yaml'
    path.write_text(yaml.safe_dump(_fleet(command_topic='cf2/odom')))
    with pytest.raises(FleetError) as err:
        load_fleet(path)
    assert 'agents[cf1].command_topic' in str(err.value)
    assert 'agents[cf2].state_topic' in str(err.value)


@pytest.mark.parametrize('change, first, second', [
    (lambda f: f['agents'][0].update(state_topic='/cf2/odom'), 'agents[cf2].state_topic',
     'agents[cf1].state_topic'),
    (lambda f: f['agents'][1].update(command_topic='t1/goal'), 'targets[t1].goal_topic',
     'agents[cf2].command_topic'),
    (lambda f: f['targets'][0].update(state_topic='cf1/cmd', goal=[0, 0, 1, 0, 0, 0]),
     'targets[t1].state_topic', 'agents[cf1].command_topic'),
    (lambda f: f['agents'][0].update(command_topic='cf1/odom'), 'agents[cf1].command_topic',
     'agents[cf1].state_topic'),
])
def test_every_topic_clash_names_both_fields(change, first, second):
    data = _fleet()
    data['targets'][0].pop('goal')
    change(data)
    _refused(data, first, second)


def test_a_command_type_that_cannot_carry_the_inputs_names_both():
    message = _refused(_fleet(command_type='geometry_msgs/msg/TwistStamped'),
                       'agents[0].command_type', 'agents[0].model', 'double_integrator',
                       'acceleration')
    assert 'TwistStamped' in message
    _refused(_fleet(model='vel', command_type='geometry_msgs/msg/AccelStamped'),
             'agents[0].command_type', "'vel'", 'velocity')
    _refused(_fleet(command_type='geometry_msgs/msg/WrenchStamped'), 'agents[0].command_type',
             'f_t,tau_x,tau_y,tau_z')
    # A model with velocity inputs takes TwistStamped and the setpoint type.
    for kind in (command_types.TWIST_STAMPED, command_types.MULTI_DOF_TRAJECTORY):
        assert fleet_from_dict(_fleet(model='vel', command_type=kind)).agents[0].command_type \
            == kind


def test_a_user_models_input_kind_is_explicit_and_checked():
    assert model_from_dict('vel', VELOCITY_MODEL).input_kind == 'velocity'
    assert model_from_dict('di', {'base': 'double_integrator'}).input_kind == 'acceleration'
    assert model_from_dict('x', {**VELOCITY_MODEL, 'input_kind': ''}).input_kind == 'other'
    with pytest.raises(ModelError, match="input_kind = 'speed'"):
        model_from_dict('bad', {**VELOCITY_MODEL, 'input_kind': 'speed'})


@pytest.mark.parametrize('agent, parts', [
    ({'command_type': 'px4_msgs/msg/TrajectorySetpoint'},
     ("agents[0].command_type = 'px4_msgs/msg/TrajectorySetpoint'", 'entry-point group',
      command_types.ENTRY_POINT_GROUP)),
    ({'command_type': 3}, ('agents[0].command_type = 3',)),
    ({'state_type': 'geometry_msgs/msg/PoseWithCovariance'}, ('agents[0].state_type',)),
    ({'min_command_rate': -1}, ('agents[0].min_command_rate', '-1')),
    ({'min_command_rate': float('nan')}, ('agents[0].min_command_rate', 'nan')),
    ({'min_command_rate': True}, ('agents[0].min_command_rate', 'True')),
    ({'state_type': POSE_STAMPED, 'measurement_noise': {'position': 0}},
     ('agents[0].measurement_noise.position', '0')),
    ({'state_type': POSE_STAMPED, 'measurement_noise': 0.01},
     ('agents[0].measurement_noise = 0.01',)),
    ({'state_type': POSE_STAMPED, 'measurement_noise': {'yaw': 0.01}},
     ('agents[0].measurement_noise', 'yaw')),
    ({'state_type': POSE_STAMPED, 'process_noise': [1, 2]},
     ('agents[0].process_noise = [1, 2]', 'one number or 3')),
    ({'state_type': POSE_STAMPED, 'process_noise': -0.1}, ('agents[0].process_noise[0]',)),
    ({'measurement_noise': {'position': 0.01}},
     ('agents[0].measurement_noise is for state_type', 'Odometry')),
    ({'state_publisher': 'mocap node'}, ("agents[0].state_publisher = 'mocap node'",)),
    ({'speed': 1}, ("unknown fields ['speed']",)),
])
def test_bad_values_name_field_and_value(agent, parts):
    _refused(_fleet(**agent), *parts)


def test_bad_fleet_level_values_name_field_and_value():
    _refused({**_fleet(), 'frame': 'NED'}, "frame = 'NED'", 'enu', 'ned')
    _refused({**_fleet(), 'state_publisher': 7}, 'state_publisher = 7')
    data = _fleet()
    data['targets'][0]['min_command_rate'] = 2               # targets take no commands
    _refused(data, "targets[0] has unknown fields ['min_command_rate']")


def test_the_example_fleets_of_the_docs_load():
    """docs/VEHICLES.md's example fleets are the shipped files, and they load.

    tests/unit/test_fleet_files.py checks what each says; tests/graph/ flies their kinds.
    """
    root = pathlib.Path(__file__).parents[2]
    text = (root / 'docs' / 'VEHICLES.md').read_text()
    linked = re.findall(r'\(\.\./dot_assign_ros/fleets/([a-z_0-9]+\.yaml)\)', text)
    shipped = sorted(p.name for p in (root / 'dot_assign_ros' / 'fleets').glob('*.yaml'))
    assert sorted(linked) == shipped and len(shipped) == 3, (linked, shipped)
    assert [load_fleet(root / 'dot_assign_ros' / 'fleets' / name).name for name in linked] == [
        name[:-len('.yaml')] for name in linked]


def test_a_fleet_with_a_safety_radius_is_taken():
    """The controllers filter with the fleet's radius (tests/graph/test_safety_graph.py)."""
    fleet = fleet_from_dict({**_fleet(), 'safety_radius': 0.3})
    assert fleet.safety_radius == 0.3
