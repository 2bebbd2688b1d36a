# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The pose Kalman filter (core/estimation.py) against its oracles.

* Van Loan's discrete process noise against numerical quadrature of its integral.
* Consistency: over many seeded runs of a linear system with known noise (poses at a
  rate that is not the command rate, 10 % dropped), the normalized estimation error
  squared (NEES) of the filter's own covariance lies in the chi-square 99 % interval.
* At a fixed rate the covariance settles at the discrete Riccati solution (scipy).
* Velocities (and the quadcopter's body rates) converge from poses only.
"""

import functools
import math

from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.core.estimation import (check_pose_observable, discrete_process_noise,
                                            EstimatedStates, EstimationError, pose_rows,
                                            PoseFilter, SETTLING_POSES)
from dot_assign_ros.core.fleet import fleet_from_dict, FleetError, POSE_STAMPED
from dot_assign_ros.core.live import (CommandHistory, Exponentials, NewestStates,
                                      propagate_agent, propagate_target)
from dot_assign_ros.core.lqt import TargetRegulator
from dot_assign_ros.core.models import get_model, model_from_dict
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest
from scipy.integrate import quad_vec
from scipy.linalg import expm, solve_discrete_are
from scipy.stats import chi2

POSE_RATE = 120.0           # Hz: not a multiple of the command rate
COMMAND_RATE = 50.0
NOISE = (0.003, 0.01)       # m, rad


def _density(model, scale=0.5):
    return scale / np.linalg.norm(model.B, axis=0)


def test_van_loan_process_noise_is_the_integral():
    model = get_model('quadcopter')
    q = _density(model)
    S = model.B @ np.diag(q ** 2) @ model.B.T
    for tau in (0.004, 1 / 120, 0.05):
        Phi, Q_d = discrete_process_noise(model.A, model.B, q, tau)
        expected, _ = quad_vec(lambda t: expm(model.A * t) @ S @ expm(model.A * t).T, 0, tau,
                               epsabs=0, epsrel=1e-12)
        np.testing.assert_allclose(Q_d, expected, rtol=1e-9, atol=1e-12 * np.abs(expected).max())
        np.testing.assert_allclose(Phi, expm(model.A * tau), rtol=1e-12, atol=1e-14)


def _stamps(rng, duration, drop=0.1):
    stamps = np.arange(1, int(duration * POSE_RATE) + 1) / POSE_RATE
    return stamps[rng.random(len(stamps)) >= drop]


def _pose(model, x, rng, noise=NOISE):
    rows, angles = pose_rows(model)
    std = np.where(angles, noise[1], noise[0])
    return x[list(rows)] + std * rng.standard_normal(len(rows))


@functools.lru_cache
def _model(name):
    return get_model(name)


@functools.lru_cache
def _regulator(name):
    return TargetRegulator.design(_model(name))


@functools.lru_cache(maxsize=4096)
def _true_noise(kind, name, tau):
    """The truth's discrete process noise over ``tau`` s (Van Loan, checked above)."""
    model = _model(name)
    A = model.A if kind == 'agent' else _regulator(name).A_cl
    return discrete_process_noise(A, model.B, _density(model), tau)[1]


def _run(kind, model_name, seed, duration=0.25, exponentials=None):
    """(true state, filter) at the last pose of one seeded run with known noise."""
    rng = np.random.default_rng(seed)
    model = _model(model_name)
    q = _density(model)
    d = model.state_dim
    x = rng.normal(0, 1, d) * np.where(np.isin(np.arange(d), pose_rows(model)[0]), 1.0, 0.3)
    if kind == 'agent':
        history = CommandHistory(model.safe_input())
        for k in range(int(duration * COMMAND_RATE) + 2):       # known commands, held
            history.hold(k / COMMAND_RATE + 0.003, 0.2 * rng.standard_normal(model.input_dim))
        kf = PoseFilter.for_agent(model, history, NOISE, q, exponentials)

        def move(x, t0, t):
            return propagate_agent(model, x, t0, t, history, exponentials)
    else:
        regulator = _regulator(model_name)
        goal = np.zeros(d)
        goal[list(model.position_indices)] = rng.normal(0, 1, 3)
        kf = PoseFilter.for_target(regulator, goal, NOISE, q, exponentials)

        def move(y, t0, t):
            return propagate_target(regulator, y, goal, t0, t, exponentials)
    t = 0.0
    kf.update(t, _pose(model, x, rng))
    # The first pose's prior on the unmeasured states must cover the truth's: draw them
    # from it, so that the run is a sample of the model the filter assumes.
    unmeasured = np.setdiff1d(np.arange(d), pose_rows(model)[0])
    x[unmeasured] = kf.state[unmeasured] + rng.standard_normal(len(unmeasured)) * \
        np.sqrt(np.diag(kf.covariance)[unmeasured])
    for stamp in _stamps(rng, duration):
        Q_d = _true_noise(kind, model_name, stamp - t)
        x = move(x, t, stamp) + rng.multivariate_normal(np.zeros(d), Q_d, method='eigh')
        t = stamp
        kf.update(t, _pose(model, x, rng))
    return x, kf


@pytest.mark.parametrize('kind, model_name', [
    ('agent', 'double_integrator'), ('target', 'double_integrator'), ('agent', 'quadcopter')])
def test_the_error_covariance_is_the_filters_own(kind, model_name, runs=100):
    """Σ NEES over independent runs ~ χ²(runs · d): inside its 99 % interval."""
    nees = []
    exponentials = Exponentials(size=4096)
    for seed in range(runs):
        x, kf = _run(kind, model_name, seed, exponentials=exponentials)
        error = x - kf.state
        nees.append(error @ np.linalg.solve(kf.covariance, error))
    dof = runs * len(x)
    low, high = chi2.ppf([0.005, 0.995], dof)
    assert low <= sum(nees) <= high, (sum(nees), low, high)


def test_the_covariance_settles_at_the_discrete_riccati_solution():
    model = get_model('double_integrator')
    q = _density(model)
    h = 1 / POSE_RATE
    kf = PoseFilter.for_agent(model, CommandHistory(model.safe_input()), NOISE, q)
    for k in range(3000):                  # the covariance does not depend on the data
        kf.update(k * h, np.zeros(3))
    prior = kf.predict(kf.stamp + h)[1]
    Phi, Q_d = discrete_process_noise(model.A, model.B, q, h)
    C = np.eye(6)[:3]
    expected = solve_discrete_are(Phi.T, C.T, Q_d, np.diag([NOISE[0] ** 2] * 3))
    np.testing.assert_allclose(prior, expected, rtol=1e-8, atol=1e-14)


@pytest.mark.parametrize('model_name', ['double_integrator', 'quadcopter'])
def test_velocities_converge_from_poses_only(model_name):
    model = get_model(model_name)
    x, kf = _run('agent', model_name, seed=3, duration=2.0)
    sigma = np.sqrt(np.diag(kf.covariance))
    unmeasured = np.setdiff1d(np.arange(model.state_dim), pose_rows(model)[0])
    error = np.abs(x - kf.state)[unmeasured]
    assert np.all(error <= 4 * sigma[unmeasured]), (error, sigma[unmeasured])
    # From 10 (state units) at the first pose to a few percent of it.
    assert np.all(sigma[unmeasured] < 0.02 * 10.0), sigma[unmeasured]


def test_a_constant_velocity_is_found():
    """Noise-free poses of a coasting double integrator: the velocity is recovered."""
    model = get_model('double_integrator')
    kf = PoseFilter.for_agent(model, CommandHistory(model.safe_input()), NOISE,
                              _density(model))
    v = np.array([1.0, -0.5, 0.2])
    for t in _stamps(np.random.default_rng(0), 3.0):
        kf.update(t, np.array([0.1, 0.2, 1.0]) + v * t)
    np.testing.assert_allclose(kf.state[3:], v, atol=1e-3)


def test_prediction_is_the_propagation_and_the_grown_covariance():
    model = get_model('double_integrator')
    history = CommandHistory(model.safe_input())
    history.hold(0.015, np.array([1.0, 0.0, -1.0]))
    q = _density(model)
    kf = PoseFilter.for_agent(model, history, NOISE, q)
    kf.update(0.0, np.array([0.0, 1.0, 2.0]))
    kf.update(0.01, np.array([0.001, 1.0, 2.0]))
    x, P = kf.predict(0.04)
    np.testing.assert_array_equal(x, propagate_agent(model, kf.state, 0.01, 0.04, history))
    Phi, Q_d = discrete_process_noise(model.A, model.B, q, 0.03)
    np.testing.assert_allclose(P, Phi @ kf.covariance @ Phi.T + Q_d, rtol=1e-12)
    with pytest.raises(EstimationError, match='cannot predict back'):
        kf.predict(0.0)


@pytest.mark.parametrize('stamp, pose, message', [
    (0.01, [0.0, 0.0], 'shape (2,)'),
    (0.01, [0.0, math.nan, 0.0], 'not finite'),
    (math.inf, [0.0, 0.0, 0.0], 'not finite'),
    (0.02, [0.0, 0.0, 0.0], 'not after the newest'),
    (0.015, [0.0, 0.0, 0.0], 'pose stamped 0.015 s is not after the newest, 0.02 s'),
])
def test_bad_poses_are_refused_and_leave_the_filter_as_it_was(stamp, pose, message):
    model = get_model('double_integrator')
    kf = PoseFilter.for_agent(model, CommandHistory(model.safe_input()), NOISE,
                              _density(model))
    kf.update(0.0, np.zeros(3))
    kf.update(0.02, np.full(3, 0.001))
    before = (kf.stamp, kf.state.copy(), kf.covariance.copy())
    with pytest.raises(EstimationError) as err:
        kf.update(stamp, np.array(pose))
    assert message in str(err.value), str(err.value)
    assert kf.stamp == before[0]
    np.testing.assert_array_equal(kf.state, before[1])
    np.testing.assert_array_equal(kf.covariance, before[2])


def test_attitude_innovations_wrap_across_pi():
    """A yaw measured at −π + 0.01 next to an estimate at π − 0.01 is 0.02 rad ahead."""
    model = get_model('quadcopter')
    kf = PoseFilter.for_agent(model, CommandHistory(model.safe_input()), NOISE,
                              _density(model))
    kf.update(0.0, np.array([0, 0, 0, math.pi - 0.01, 0, 0]))
    kf.update(0.01, np.array([0, 0, 0, -math.pi + 0.01, 0, 0]))
    assert math.pi - 0.01 < kf.state[3] < math.pi + 0.011, kf.state[3]


def _yaw_di(yaw_name):
    """A double integrator with a yaw axis (8 states); a pose reads the yaw if named psi."""
    A, B = np.zeros((8, 8)), np.zeros((8, 4))
    A[0:3, 3:6] = np.eye(3)
    A[6, 7] = 1.0
    B[3:6, 0:3] = np.eye(3)
    B[7, 3] = 1.0
    return {'A': A.tolist(), 'B': B.tolist(), 'Q': np.diag([1e3] * 3 + [0] * 3 + [1, 0]).tolist(),
            'R': np.eye(4).tolist(),
            'state_names': ['x', 'y', 'z', 'vx', 'vy', 'vz', yaw_name, 'yaw_rate']}


def test_a_state_no_pose_can_see_is_refused_naming_it():
    model = model_from_dict('yaw_di', _yaw_di('yaw'))
    with pytest.raises(EstimationError, match='moving yaw'):
        check_pose_observable(model)
    data = {'models': {'yaw_di': _yaw_di('yaw')},
            'agents': [{'name': 'cf1', 'model': 'yaw_di', 'state_type': POSE_STAMPED,
                        'command_type': 'trajectory_msgs/msg/MultiDOFJointTrajectory'}],
            'targets': [{'name': 't1', 'model': 'double_integrator',
                         'goal': [0, 0, 1, 0, 0, 0]}], 'control_period': 0.02}
    with pytest.raises(FleetError, match=r'agents\[0\]\.state_type.*moving yaw'):
        fleet_from_dict(data)
    # Named psi, the pose's yaw reads it: the same model is estimable.
    data['models']['yaw_di'] = _yaw_di('psi')
    assert fleet_from_dict(data).agents[0].state_type == POSE_STAMPED


def test_a_pose_message_gives_the_filters_rows():
    """PoseStamped → (position, ψ θ φ): the rows the filter measures, as Odometry holds them."""
    quad, di = get_model('quadcopter'), get_model('double_integrator')
    x = np.array([1.0, -2, 3, 0.3, -0.2, 0.1, 0, 0, 0, 0, 0, 0])
    msg = PoseStamped()
    msg.pose = conv.state_to_odometry(x, quad, 1.0).pose.pose
    z = conv.pose_to_measurement(msg, quad)
    np.testing.assert_allclose(z, x[list(pose_rows(quad)[0])], rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(conv.pose_to_measurement(msg, di), x[:3])
    msg.pose.position.y = math.nan
    with pytest.raises(conv.ConversionError, match=r'PoseStamped\.pose\.position\.y is nan'):
        conv.pose_to_measurement(msg, di)
    msg.pose.position.y = 0.0
    msg.pose.orientation.w = 2.0
    with pytest.raises(conv.ConversionError, match='PoseStamped.pose.orientation has norm'):
        conv.pose_to_measurement(msg, di)


# ------------------------------------------------- the nodes' intake (core, then bytes)
def test_estimated_states_feed_the_newest_states_with_the_filters_posteriors():
    model = get_model('double_integrator')
    history = CommandHistory(model.safe_input())
    history.hold(0.0, np.array([0.2, -0.1, 0.0]))
    store = NewestStates()
    estimates = EstimatedStates(store)
    estimates.track('own', PoseFilter.for_agent(model, history, (0.003, 0.01), _density(model)))
    rng = np.random.default_rng(3)
    truth = lambda t: np.array([0.1 * t ** 2, -0.05 * t ** 2, 1.0])     # noqa: E731
    for k in range(SETTLING_POSES):
        assert not estimates.settled('own')
        t = k / 120.0
        assert estimates.offer('own', t, truth(t) + 0.003 * rng.standard_normal(3))
        stamp, state = store.newest('own')
        assert stamp == t and np.array_equal(state, estimates.filters['own'].state)
    assert estimates.settled('own') and estimates.settled('not estimated')
    before = estimates.filters['own'].state.copy()
    # An older or equal stamp is refused (as NewestStates refuses one), a NaN raises:
    # either way the filter and the store are unchanged.
    assert not estimates.offer('own', t, truth(t))
    with pytest.raises(EstimationError, match='not finite'):
        estimates.offer('own', t + 0.01, [math.nan, 0.0, 0.0])
    assert np.array_equal(estimates.filters['own'].state, before)
    assert store.newest('own')[0] == t
    # Settled: velocity (0.2 t, -0.1 t, 0) to within a few cm/s after 30 poses.
    assert np.allclose(before[3:], [0.2 * t, -0.1 * t, 0.0], atol=0.05), before


def test_pose_channel_reads_the_bytes_as_the_message():
    from dot_assign_ros.ros.channels import PoseChannel
    from rclpy.serialization import serialize_message
    model = get_model('quadcopter')
    channel = PoseChannel(model)
    msg = PoseStamped()
    msg.header.frame_id, msg.header.stamp = 'map', conv.to_stamp(12.5)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = 1.0, -2.0, 3.0
    msg.pose.orientation.z, msg.pose.orientation.w = math.sin(0.15), math.cos(0.15)
    z, stamp = channel.to_pose(serialize_message(msg), 'map')
    z_msg, _ = channel.to_pose(msg, 'map')
    assert np.array_equal(z, z_msg) and conv.stamp_to_seconds(stamp) == 12.5
    assert np.allclose(z, [1.0, -2.0, 3.0, 0.3, 0.0, 0.0])          # x y z ψ θ φ
    with pytest.raises(conv.ConversionError, match="frame_id is 'map', expected 'odom'"):
        channel.to_pose(serialize_message(msg), 'odom')
    msg.pose.position.y = math.nan
    with pytest.raises(conv.ConversionError, match='PoseStamped.pose.position.y is nan'):
        channel.to_pose(serialize_message(msg), 'map')


def test_a_ned_pose_of_a_point_mass_reads_in_enu_and_attitudes_are_refused():
    from dot_assign_ros.ros.channels import PoseChannel
    from rclpy.serialization import serialize_message
    channel = PoseChannel(get_model('double_integrator'), 'ned')
    msg = PoseStamped()
    msg.header.frame_id, msg.header.stamp = 'map', conv.to_stamp(1.0)
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = 1.0, -2.0, 3.0
    msg.pose.orientation.w = 1.0
    z, _ = channel.to_pose(serialize_message(msg), 'map')
    assert np.array_equal(z, [-2.0, 1.0, -3.0])             # north, east, down → east, north, up
    with pytest.raises(ValueError, match="PoseStamped states of model 'quadcopter' in a 'ned' "
                                         'fleet'):
        PoseChannel(get_model('quadcopter'), 'ned')
