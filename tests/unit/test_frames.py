# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""ENU ↔ NED conversion of states and inputs (core/frames.py), both ways.

The oracle for "a NED world seen as ENU": each built-in's dynamics written by hand in
NED axes, flown by the ENU controller through the conversions, costs exactly what the
same run in ENU costs and what the LQT predicts.
"""

from dot_assign_ros.core import frames
from dot_assign_ros.core.fleet import fleet_from_dict, FleetError
from dot_assign_ros.core.lqt import DigitalLQT, TargetRegulator, zoh_discretize
from dot_assign_ros.core.models import get_model, LinearModel, model_from_dict
import numpy as np
import pytest

VELOCITY_MODEL = {'A': np.zeros((3, 3)).tolist(), 'B': np.eye(3).tolist(),
                  'Q': (1e3 * np.eye(3)).tolist(), 'R': np.eye(3).tolist(),
                  'state_names': ['x', 'y', 'z'], 'input_names': ['vx', 'vy', 'vz'],
                  'input_kind': 'velocity'}


def _models():
    return [get_model('double_integrator'), get_model('quadcopter'),
            model_from_dict('vel', VELOCITY_MODEL)]


@pytest.mark.parametrize('model', _models(), ids=lambda m: m.name)
def test_round_trips_are_the_identity(model):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(5, model.state_dim))
    u = rng.normal(size=(5, model.input_dim))
    for frame in (frames.ENU, frames.NED):
        np.testing.assert_array_equal(
            frames.states_to_enu(model, frames.states_from_enu(model, x, frame), frame), x)
        np.testing.assert_array_equal(
            frames.inputs_to_enu(model, frames.inputs_from_enu(model, u, frame), frame), u)
    np.testing.assert_array_equal(frames.states_from_enu(model, x, frames.ENU), x)


def test_the_double_integrators_axes():
    model = get_model('double_integrator')
    np.testing.assert_array_equal(
        frames.states_from_enu(model, np.array([1.0, 2, 3, 4, 5, 6]), 'ned'),
        [2, 1, -3, 5, 4, -6])
    np.testing.assert_array_equal(frames.inputs_from_enu(model, np.array([1.0, 2, 3]), 'ned'),
                                  [2, 1, -3])


def _ned_quadcopter(enu: LinearModel) -> LinearModel:
    """The quadcopter written by hand in NED axes, from the ENU model's parameters.

    Axes swap x ↔ y and flip z, so the pitch and roll couplings trade places with the
    sign of g flipped (u̇ = +g θ, v̇ = −g φ), the x and y inertias swap, and the thrust and
    yaw torque keep their signs in the new variables (f_t, τz are negated with their axes).
    """
    g = -enu.A[6, 4]
    mass, Ixx, Iyy, Izz = (-1 / enu.B[8, 0], 1 / enu.B[9, 1], 1 / enu.B[10, 2],
                           1 / enu.B[11, 3])
    A = np.zeros((12, 12))
    A[0, 6] = A[1, 7] = A[2, 8] = 1.0
    A[3, 11] = A[4, 10] = A[5, 9] = 1.0
    A[6, 4] = g
    A[7, 5] = -g
    B = np.zeros((12, 4))
    B[8, 0] = -1.0 / mass
    B[9, 1] = 1.0 / Iyy
    B[10, 2] = 1.0 / Ixx
    B[11, 3] = 1.0 / Izz
    return LinearModel(name='quadcopter_ned', A=A, B=B, Q=enu.Q, R=enu.R,
                       state_names=enu.state_names, input_names=enu.input_names)


@pytest.mark.parametrize('name', ['double_integrator', 'quadcopter'])
def test_a_ned_world_seen_as_enu_costs_the_same(name):
    model = get_model(name)
    # The DI is the same in NED axes; the quadcopter is not (see _ned_quadcopter).
    ned = model if name == 'double_integrator' else _ned_quadcopter(model)
    T, S = frames.state_map(model), frames.input_map(model)
    np.testing.assert_array_equal(T @ model.A @ T, ned.A)
    np.testing.assert_allclose(T @ model.B @ S, ned.B, rtol=1e-15)
    period = 0.02 if name == 'double_integrator' else 0.01
    lqt = DigitalLQT(model, model, period)
    regulator = TargetRegulator.design(model)
    rng = np.random.default_rng(4)
    d = model.state_dim
    x0, y0, goal = rng.normal(size=d) * 0.3, rng.normal(size=d) * 0.3, np.zeros(d)
    goal[:3] = [1.0, -2.0, 0.5]
    x0[:3] += [3.0, 1.0, -1.0]
    Phi, Gamma = zoh_discretize(model, period)
    Phi_ned, Gamma_ned = zoh_discretize(ned, period)
    E = regulator.transition(period)
    runs = {}
    for frame in ('enu', 'ned'):
        x = frames.states_from_enu(model, x0, frame)          # the world's own numbers
        y = frames.states_from_enu(model, y0, frame)
        g = frames.states_from_enu(model, goal, frame)
        cost = 0.0
        for _ in range(int(8.0 / period)):
            xe, ye = (frames.states_to_enu(model, v, frame) for v in (x, y))
            u = lqt.control(xe[None], ye[None], goal[None])       # the ENU controller
            cost += lqt.interval_cost(lqt.shifted(xe[None], ye[None], goal[None]), u)[0]
            command = frames.inputs_from_enu(model, u[0], frame)  # out to the world
            if frame == 'enu':
                x = Phi @ x + Gamma @ command
                y = goal + E @ (y - goal)
            else:
                x = Phi_ned @ x + Gamma_ned @ command
                y = g + (T @ E @ T) @ (y - g)
        runs[frame] = (cost, frames.states_to_enu(model, x, frame))
    assert runs['ned'][0] == pytest.approx(runs['enu'][0], rel=1e-9)
    np.testing.assert_allclose(runs['ned'][1], runs['enu'][1], rtol=1e-9, atol=1e-9)
    predicted = lqt.pair_costs(x0[None], y0[None], goal[None])[0]
    assert runs['ned'][0] == pytest.approx(predicted, rel=1e-3)


def test_what_cannot_be_converted_is_refused_by_name():
    yawless = model_from_dict('m', {**VELOCITY_MODEL, 'state_names': ['x', 'y', 'h']})
    with pytest.raises(frames.FrameError, match=r"model 'm'.*x,y without z"):
        frames.check_convertible(yawless)
    odd = model_from_dict('o', {**VELOCITY_MODEL, 'input_names': ['a', 'b', 'c']})
    with pytest.raises(frames.FrameError, match='cannot convert its inputs a,b,c'):
        frames.check_convertible(odd)
    with pytest.raises(frames.FrameError, match="frame = 'nwu'"):
        frames.states_to_enu(get_model('double_integrator'), np.zeros(6), 'nwu')


def _fleet(frame, model='double_integrator'):
    return {'frame': frame, 'control_period': 0.02,
            'models': {'vel': VELOCITY_MODEL,
                       'odd': {**VELOCITY_MODEL, 'input_names': ['a', 'b', 'c']}},
            'agents': [{'name': 'cf1', 'model': model}],
            'targets': [{'name': 't1', 'model': 'double_integrator',
                         'goal': [1, 2, -3, 0, 0, 0]}]}


def test_a_ned_fleets_goals_are_read_in_ned_and_its_models_checked():
    enu, ned = fleet_from_dict(_fleet('enu')), fleet_from_dict(_fleet('ned'))
    np.testing.assert_array_equal(enu.targets[0].goal, [1, 2, -3, 0, 0, 0])
    np.testing.assert_array_equal(ned.targets[0].goal, [2, 1, 3, 0, 0, 0])
    assert fleet_from_dict(_fleet('ned', 'vel')).frame == 'ned'
    with pytest.raises(FleetError, match=r"frame = 'ned': agents\[0\]\.model = 'odd'"):
        fleet_from_dict(_fleet('ned', 'odd'))
    assert fleet_from_dict(_fleet('enu', 'odd')).frame == 'enu'
