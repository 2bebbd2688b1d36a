# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Live timing on worlds of real vehicles' interfaces, written here (issue 23).

Each world (:class:`VehicleWorld`) is plain rclpy in the test process, like
:class:`tests.graph.test_live.OdometryWorld`, but with the physics and the command message
of a kind of vehicle:

* ``velocity``: a velocity-controlled vehicle, p' = v, v' = (v_cmd − v)/τ, taking
  ``TwistStamped`` (Gazebo's multicopter velocity controller, a mobile base); the fleet
  describes it as a user model with velocity inputs (A = [[0, I], [0, −I/τ]],
  B = [[0], [I/τ]]);
* ``setpoint``: a flight stack that tracks ``MultiDOFJointTrajectory`` full-state setpoints
  with its own PD controller (MAVROS, rotors_simulator), point 0 extrapolated from its stamp;
* ``accel``: a double integrator taking ``AccelStamped`` (today's);
* ``user``: a tracker of position and velocity setpoints in a user's message (here a
  ``nav_msgs/Odometry``, as Crazyswarm2's ``FullState``), mapped by a user adapter that a
  real distribution registers through its entry point, found by the nodes' processes.

The linear kinds (``velocity``, ``accel``) integrate their model exactly, apply each
command from its stamp (when it acts: the world has no transport latency, as OdometryWorld)
and publish a state only once every agent has commanded at or after its time (then it is
final: what the world did, however late the machine delivers); the trackers (``setpoint``,
``user``) hold each command from receipt, integrated in steps of ``DT``. Each world
publishes full ``nav_msgs/Odometry`` states at 37 Hz or, seen by motion capture
(``poses=Poses(...)``), only ``geometry_msgs/PoseStamped`` at the poses' rate (120 Hz: not
a multiple of the control rate) with seeded noise and dropped frames, in ENU or
(``frame: ned``) NED, and takes its commands in the same frame. ``assignment_node`` and
``controllers`` run as real processes. Checked: they plan once, on the optimal pairs (the
oracle: every permutation's LQT cost from the world's true states at the plan's time, in
ENU), with the predicted cost of the oracle whatever the world's frame (exactly for full
states; within ``PREDICTED_ON_POSES`` on estimates), and land every agent on its target
(``LANDED``). And ``min_command_rate``: a controller with no clock to tick on still
streams its held command.
"""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys
import textwrap
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.core import command_types, frames
from dot_assign_ros.core.fleet import fleet_from_dict
from dot_assign_ros.core.kinds import Mode
from dot_assign_ros.core.lqt import van_loan, zoh_discretize
from dot_assign_ros.core.models import get_model, LinearModel
from dot_assign_ros.core.planning import Pricing
from dot_assign_ros.ros import qos
from geometry_msgs.msg import AccelStamped, PoseStamped, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from trajectory_msgs.msg import MultiDOFJointTrajectory
import yaml

from .test_live import _start, _stop, Poses, STATE_RATE
from ..rosutil import Observer

PERIOD = 0.02                       # control period (s)
TAU = 0.1                           # s: the velocity vehicle's lag
KP, KD = 25.0, 10.0                 # the setpoint world's own tracker (1/s², 1/s)
DT = 0.001                          # s: the trackers' integration step
LANDED = 0.05                       # m: an agent on its target
PREDICTED_ON_POSES = 0.05           # the plan's predicted cost on estimates, rel. to the oracle
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
#: The mocap world of the issue: 3 mm of noise, 10 % of the frames dropped, 120 Hz.
MOCAP = Poses(noise=0.003, drop=0.1, rate=120.0, seed=23)

#: The fleet's model of the velocity vehicle (a user model: exact for this world).
VELOCITY_MODEL = {
    'A': np.block([[np.zeros((3, 3)), np.eye(3)],
                   [np.zeros((3, 3)), -np.eye(3) / TAU]]).tolist(),
    'B': np.vstack([np.zeros((3, 3)), np.eye(3) / TAU]).tolist(),
    'Q': np.diag([4.0] * 3 + [0.0] * 3).tolist(), 'R': np.eye(3).tolist(),
    'state_names': ['x', 'y', 'z', 'vx', 'vy', 'vz'], 'input_names': ['vx', 'vy', 'vz'],
    'input_kind': 'velocity'}
GENTLE_DI = {'base': 'double_integrator', 'Q': np.diag([4.0] * 3 + [0.0] * 3).tolist()}
COMMANDS = {'velocity': ('geometry_msgs/msg/TwistStamped', TwistStamped),
            'setpoint': ('trajectory_msgs/msg/MultiDOFJointTrajectory', MultiDOFJointTrajectory),
            'accel': ('geometry_msgs/msg/AccelStamped', AccelStamped),
            'user': ('lab_msgs/msg/FullState', Odometry)}
AGENTS = {'cf1': [-2.0, 1.0, 0.5], 'cf2': [2.5, -1.5, 1.0], 'cf3': [0.5, 2.5, 1.5]}
TARGETS = {'t1': [2.0, -2.0, 1.2], 't2': [1.0, 2.0, 0.8], 't3': [-2.5, 0.5, 1.0]}

#: How the worlds write their (point-mass) states as Odometry.
_POINT_MASS = get_model('double_integrator')
#: The physics of the linear kinds: the model (A, B) the world integrates exactly.
WORLD_MODELS = {
    'velocity': LinearModel(name='velocity_drone', A=np.array(VELOCITY_MODEL['A']),
                            B=np.array(VELOCITY_MODEL['B']), Q=np.eye(6), R=np.eye(3),
                            input_names=('vx', 'vy', 'vz'), input_kind='velocity'),
    'accel': _POINT_MASS}


def _vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


def _rest(position) -> np.ndarray:
    """The state (6,) at rest at ``position`` (3,)."""
    return np.concatenate([position, np.zeros(3)])


class VehicleWorld(Observer):
    """Vehicles of one ``kind`` (see the module docstring) in ``frame`` (enu or ned).

    ``agents``: name → initial position (3,), at rest; ``targets``: name → position, at
    rest on their goals. Positions are given in ENU and kept in the world's own frame.
    ``publish_states``: False for a world that only listens to commands. ``poses``: a
    :class:`~tests.graph.test_live.Poses`: seen by motion capture only, on
    ``/<name>/pose`` (``frames`` counts the published and dropped frames).
    """

    def __init__(self, domain_id, kind, frame, agents, targets, publish_states=True,
                 poses=None):
        super().__init__(domain_id, 'test_world')
        node = self.node
        self.kind, self.frame, self.poses = kind, frame, poses
        self.model = WORLD_MODELS.get(kind)          # None: a tracker (Euler steps)
        to_world = frames.AXES if frame == frames.NED else np.eye(3)
        self.x = {a: _rest(to_world @ np.array(p, dtype=float)) for a, p in agents.items()}
        self.targets = {t: _rest(to_world @ np.array(p, dtype=float))
                        for t, p in targets.items()}
        self.command = {a: None for a in agents}        # (receipt s, stamp s, message)
        self.received = {a: [] for a in agents}          # (monotonic s, message)
        self.lock = threading.Lock()
        self.t_last = self.now()
        # The linear kinds' record: per agent (t0, x0, u) pieces, u held from t0 on; the
        # trackers': (t, x) after each advance.
        self.pieces = {a: [(self.t_last, x.copy(), np.zeros(3))] for a, x in self.x.items()}
        self.snapshots = {a: [(self.t_last, x.copy())] for a, x in self.x.items()}
        self.newest_stamp = {a: -math.inf for a in agents}
        self.rate = STATE_RATE if poses is None else poses.rate
        self.rng = np.random.default_rng(0 if poses is None else poses.seed)
        self.frames = {'published': 0, 'dropped': 0}
        self._next_sample = self.t_last                  # the next state's time (grid)
        msg_type, topic = (Odometry, 'odom') if poses is None else (PoseStamped, 'pose')
        self.pubs = {n: node.create_publisher(msg_type, f'/{n}/{topic}', 10)
                     for n in [*agents, *targets]}
        msg_type = COMMANDS[kind][1]
        for a in agents:
            node.create_subscription(msg_type, f'/{a}/cmd',
                                     lambda m, a=a: self._on_command(a, m), 10)
        self.subscribe(DiagnosticArray, '/plan', qos.PLANS)
        if publish_states:
            node.create_timer(1.0 / self.rate, self._publish)

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    # ------------------------------------------------------------------- the physics
    def _on_command(self, agent, msg):
        with self.lock:
            t = self.now()
            stamp = conv.stamp_to_seconds(msg.header.stamp)
            self.received[agent].append((time.monotonic(), msg))
            self.newest_stamp[agent] = max(self.newest_stamp[agent], stamp)
            if self.model is None:
                self._advance(t)
                self.command[agent] = (t, stamp, msg)
                return
            # From its stamp (never before the newest piece: a repeat acts as it comes).
            pieces = self.pieces[agent]
            start = max(stamp, pieces[-1][0])
            x = self.state_at(agent, start)
            if pieces[-1][0] == start:
                pieces.pop()
            pieces.append((start, x, self._input(msg)))

    def _input(self, msg) -> np.ndarray:
        """The linear kind's input (du,) in a command, in the world's frame."""
        return _vec(msg.twist.linear if self.kind == 'velocity' else msg.accel.linear)

    def state_at(self, agent, t) -> np.ndarray:
        """The agent's state at ``t`` from its record.

        Exact (ZOH) for a linear kind; for a tracker, its newest snapshot at or before
        ``t`` (at most one publish or command apart: a few ms).
        """
        if self.model is None:
            return next((x for s, x in reversed(self.snapshots[agent]) if s <= t),
                        self.snapshots[agent][0][1]).copy()
        pieces = self.pieces[agent]
        t0, x0, u = next((p for p in reversed(pieces) if p[0] <= t), pieces[0])
        Phi, Gamma = zoh_discretize(self.model, t - t0)
        return Phi @ x0 + Gamma @ u

    def _acceleration(self, agent, t) -> np.ndarray:
        """A tracker's acceleration at ``t`` under its newest command (world frame)."""
        held = self.command[agent]
        p, v = self.x[agent][:3], self.x[agent][3:]
        if held is None:
            return np.zeros(3)
        _, stamp, msg = held
        if self.kind == 'user':            # position and velocity, from the stamp on
            v_sp = _vec(msg.twist.twist.linear)
            p_sp = _vec(msg.pose.pose.position) + v_sp * (t - stamp)
            return KP * (p_sp - p) + KD * (v_sp - v)
        point = msg.points[0]
        s = t - stamp                  # the setpoint extrapolated from its stamp
        a_sp = _vec(point.accelerations[0].linear)
        v_sp = _vec(point.velocities[0].linear) + a_sp * s
        p_sp = _vec(point.transforms[0].translation) + _vec(point.velocities[0].linear) * s \
            + 0.5 * a_sp * s * s
        return a_sp + KP * (p_sp - p) + KD * (v_sp - v)

    def _advance(self, t):
        """The trackers to world time ``t`` (semi-implicit Euler steps of DT)."""
        while self.t_last < t:
            h = min(DT, t - self.t_last)
            for a, x in self.x.items():
                v = x[3:] + h * self._acceleration(a, self.t_last)
                self.x[a] = np.concatenate([x[:3] + h * v, v])
            self.t_last += h
        for a, x in self.x.items():
            self.snapshots[a].append((self.t_last, x.copy()))

    def _states(self, t) -> tuple:
        """(time, agent states) to publish at ``t``, or None when nothing new is final."""
        if self.model is None:
            self._advance(t)
            return t, dict(self.x)
        final = min(t, *self.newest_stamp.values())
        if final < self._next_sample:
            return None
        period = 1.0 / self.rate
        t = self._next_sample + period * math.floor((final - self._next_sample) / period)
        self._next_sample = t + period
        return t, {a: self.state_at(a, t) for a in self.x}

    def _publish(self):
        with self.lock:
            due = self._states(self.now())
            if due is None:
                return
            t, states = due
            states.update(self.targets)
            msgs = [(n, self._message(s, t, n)) for n, s in states.items()]
        for name, msg in msgs:
            if msg is not None:
                self.pubs[name].publish(msg)

    def _message(self, state, t, name):
        """The state as the world shows it: Odometry, or a pose (None: a dropped frame)."""
        if self.poses is None:
            return conv.state_to_odometry(state, _POINT_MASS, t, 'map', f'{name}/base_link')
        msg = self.poses.measure(self.rng, state, t)
        self.frames['dropped' if msg is None else 'published'] += 1
        return msg

    # ------------------------------------------------------------------ what happened
    def plans(self):
        return [conv.msg_to_plan(m)[0] for m in list(self.messages.get('/plan', []))]

    def position(self, agent) -> np.ndarray:
        """The agent's position now (world frame)."""
        if self.model is None:
            return self.x[agent][:3].copy()
        return self.state_at(agent, self.now())[:3]

    def enu_states(self, t) -> np.ndarray:
        """The agents' true states (agents, d) at ``t``, in ENU (point masses converted)."""
        with self.lock:
            x = np.array([self.state_at(a, t) for a in self.x])
        if self.frame == frames.NED:
            x = x @ np.kron(np.eye(2), frames.AXES).T
        return x

    def separations(self, plan, agents, targets) -> dict:
        with self.lock:
            return {agents[i]: float(np.linalg.norm(self.position(agents[i])
                                                    - self.targets[targets[j]][:3]))
                    for i, j in plan.assignment.items()}

    def cost_since(self, t0: float, t1: float, assignment: dict, agents, targets, lqt,
                   R) -> float:
        """A linear kind's exact cost of the assigned pairs over [t0, t1], plus the cost-to-go.

        ∫ (z̃ᵀ Q_z z̃ + uᵀ R u) dt over the record (each piece exactly, ``van_loan``), then
        ``lqt``'s cost-to-go from the states at ``t1``; the targets rest on their goals.
        """
        with self.lock:
            pieces = {a: list(p) for a, p in self.pieces.items()}
        total = 0.0
        for i, j in assignment.items():
            a, goal = agents[i], self.targets[targets[j]]
            ends = [p[0] for p in pieces[a][1:]] + [t1]
            for (s0, x0, u), s1 in zip(pieces[a], ends):
                start, end = max(s0, t0), min(s1, t1)
                if end <= start:
                    continue
                Phi, Gamma = zoh_discretize(self.model, start - s0)
                x = Phi @ x0 + Gamma @ u
                _, _, W = van_loan(lqt.F, lqt.G, lqt.Q_z, R, end - start)
                w = np.concatenate([lqt.shifted(x[None], goal[None], goal[None])[0], u])
                total += float(w @ W @ w)
            x_end = self.state_at(a, t1)
            total += float(lqt.pair_costs(x_end[None], goal[None], goal[None])[0])
        return total


def _fleet(tmp_path, kind, frame, min_command_rate=0.0, period=PERIOD, poses=None):
    """The fleet file of a world of ``kind`` in ``frame`` (goals written in that frame).

    ``poses``: the world's :class:`Poses`: every member's state is a ``PoseStamped`` on
    ``<name>/pose`` with its noise (the filters assume 0.5 mm when the poses are exact).
    """
    model = 'velocity_drone' if kind == 'velocity' else 'gentle_di'
    to_world = frames.AXES if frame == frames.NED else np.eye(3)

    def seen(name) -> dict:
        """How the fleet hears ``name``: the default Odometry, or its poses."""
        if poses is None:
            return {}
        return {'state_topic': f'{name}/pose', 'state_type': POSE_STAMPED,
                'measurement_noise': {'position': max(poses.noise, 0.0005)}}
    data = {'name': f'{kind}_{frame}', 'control_period': period, 'frame': frame,
            **({'replan_period': period} if period > 0.1 else {}),
            'models': {'velocity_drone': VELOCITY_MODEL, 'gentle_di': GENTLE_DI},
            'agents': [{'name': a, 'model': model, 'command_topic': f'{a}/cmd',
                        'command_type': COMMANDS[kind][0], **seen(a),
                        **({'min_command_rate': min_command_rate} if min_command_rate
                           else {})} for a in AGENTS],
            'targets': [{'name': t, 'model': model, **seen(t),
                         'goal': _rest(to_world @ np.array(p)).tolist()}
                        for t, p in TARGETS.items()]}
    path = tmp_path / 'fleet.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def _pricing(tmp_path, kind) -> tuple:
    """(ENU fleet, its digital LQT of the agent→target pair) of a world of ``kind``."""
    fleet = fleet_from_dict(yaml.safe_load(_fleet(tmp_path, kind, frames.ENU).read_text()))
    pricing = Pricing(fleet.models, Mode.DIGITAL, PERIOD)
    return fleet, pricing.pair(fleet.agent_models[0], fleet.target_models[0])


def _oracle(tmp_path, kind, states=None):
    """(assignment, cost, margin): the optimal pairs from the agents' ``states`` (ENU).

    ``states`` (agents, d), in AGENTS' order; default the initial states (at rest). By
    brute force over every permutation; margin: the second best's cost over the best's,
    minus 1.
    """
    fleet, lqt = _pricing(tmp_path, kind)
    x = np.array([_rest(p) for p in AGENTS.values()] if states is None else states)
    goals = np.array([m.goal for m in fleet.targets])
    cost = np.array([[lqt.pair_costs(x[i][None], goals[j][None], goals[j][None])[0]
                      for j in range(len(goals))] for i in range(len(x))])
    totals = sorted((sum(cost[i, j] for i, j in enumerate(perm)), perm)
                    for perm in itertools.permutations(range(len(goals))))
    (best, perm), (second, _) = totals[0], totals[1]
    return dict(enumerate(perm)), float(best), float(second / best - 1.0)


#: A user's package: its adapter of the command type ``lab_msgs/msg/FullState``.
ADAPTER_MODULE = """
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry


class FullStateSetpoint:
    '''The predicted position and velocity when the command acts, as an Odometry.'''

    message_type = Odometry

    def check(self, model):
        if model.state_dim > 6:
            raise ValueError(f'takes point masses, not {model.state_dim} states')

    def to_msg(self, command):
        position, velocity, _ = command.setpoint()       # in the fleet's frame
        msg = Odometry()
        sec, nanosec = divmod(round(command.stamp * 1e9), 10 ** 9)
        msg.header.stamp = Time(sec=int(sec), nanosec=int(nanosec))
        msg.header.frame_id, msg.child_frame_id = command.frame_id, command.agent
        p, v = msg.pose.pose.position, msg.twist.twist.linear
        p.x, p.y, p.z = position.tolist()
        v.x, v.y, v.z = velocity.tolist()
        return msg
"""


@pytest.fixture
def user_adapter(tmp_path, monkeypatch):
    """A real distribution registering the adapter, on this and the nodes' paths."""
    site = tmp_path / 'site'
    info = site / 'lab_adapters-0.1.dist-info'
    info.mkdir(parents=True)
    (site / 'lab_adapters.py').write_text(ADAPTER_MODULE)
    (info / 'METADATA').write_text('Metadata-Version: 2.1\nName: lab-adapters\nVersion: 0.1\n')
    (info / 'entry_points.txt').write_text(textwrap.dedent(f"""
        [{command_types.ENTRY_POINT_GROUP}]
        lab_msgs/msg/FullState = lab_adapters:FullStateSetpoint
        """))
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv('PYTHONPATH', os.pathsep.join(
        [str(site), *filter(None, [os.environ.get('PYTHONPATH')])]))
    return 'lab_msgs/msg/FullState'


def _fly(domain_id, tmp_path, kind, frame, poses=None):
    """Fly a world of ``kind`` in ``frame`` with the real nodes; what the test checks.

    Returns (plan, landed, separations, plans, received counts, newest command of each
    agent, the oracle (assignment, cost, margin) on the true states at the plan's time,
    world frames).
    """
    names, target_names = list(AGENTS), list(TARGETS)
    fleet = _fleet(tmp_path, kind, frame, poses=poses)
    world = VehicleWorld(domain_id, kind, frame, AGENTS, TARGETS, poses=poses)
    procs = _start(domain_id, tmp_path, fleet, names, '-p', 'agent_timeout:=30.0',
                   '-p', 'state_timeout:=30.0')
    try:
        # Generous: at load 20 both processes took over 120 s to start (imports).
        assert world.wait_for(lambda m: m.get('/plan'), 300), 'no plan'
        plan = world.plans()[0]
        landed = world.wait_for(
            lambda m: max(world.separations(plan, names, target_names).values()) < LANDED,
            120)
        separations = world.separations(plan, names, target_names)
        plans = world.plans()
        truth = world.enu_states(plan.time)
        with world.lock:
            received = {a: len(r) for a, r in world.received.items()}
            newest = {a: r[-1][1] for a, r in world.received.items()}
            seen = dict(world.frames)
    finally:
        outputs = _stop(procs)
        world.close()
    assert 'Traceback' not in ''.join(outputs.values()), outputs
    return (plan, landed, separations, plans, received, newest,
            _oracle(tmp_path, kind, truth), seen)


def _check_setpoints(newest):
    """While the policy flies: point 0 when the command acts, then 5 look-ahead points.

    The look-ahead points are the closed loop's, a control period apart.
    """
    for agent, msg in newest.items():
        assert msg.joint_names == [agent], msg.joint_names
        after = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in msg.points]
        assert np.allclose(after, PERIOD * np.arange(6), atol=1e-9), (agent, after)


@pytest.mark.parametrize('kind, frame', [('velocity', 'enu'), ('setpoint', 'enu'),
                                         ('setpoint', 'ned'), ('accel', 'ned'),
                                         ('velocity', 'ned'), ('user', 'enu')])
def test_live_nodes_fly_vehicles_of_each_command_type(domain_id, tmp_path, user_adapter, kind,
                                                      frame):
    plan, landed, separations, plans, received, newest, (assignment, optimum, _), _ = _fly(
        domain_id, tmp_path, kind, frame)
    assert len(plans) == 1, [(p.plan_id, p.time) for p in plans]
    assert plan.assignment == assignment, (plan.assignment, assignment)
    # The agents held still until the plan: its predicted cost is the ENU oracle's, in
    # either frame (the NED states were converted in exactly).
    assert abs(plan.predicted_cost - optimum) <= 1e-6 * optimum, (plan.predicted_cost, optimum)
    assert landed, separations
    assert min(received.values()) > 50, received
    if kind == 'setpoint':
        _check_setpoints(newest)
    print(f'{kind}/{frame}: plan cost {plan.predicted_cost:.6f} (oracle {optimum:.6f}); '
          f'separations {separations}')


@pytest.mark.parametrize('kind, frame', [('velocity', 'enu'), ('setpoint', 'enu'),
                                         ('velocity', 'ned'), ('setpoint', 'ned')])
def test_live_nodes_fly_vehicles_seen_only_by_motion_capture(domain_id, tmp_path, kind, frame):
    """The issue's world: ``PoseStamped`` only (3 mm, 10 % dropped, 120 Hz).

    Every member through its Kalman filter; the velocity vehicles with their lag on
    ``TwistStamped`` and the setpoint tracker on ``MultiDOFJointTrajectory``, both also
    in NED.
    """
    plan, landed, separations, plans, received, newest, oracle, seen = _fly(
        domain_id, tmp_path, kind, frame, poses=MOCAP)
    assignment, optimum, margin = oracle
    assert len(plans) == 1, [(p.plan_id, p.time) for p in plans]
    # The optimal pairs win clearly (so estimates a few mm off cannot flip them) ...
    assert margin > 0.05, margin
    assert plan.assignment == assignment, (plan.assignment, assignment, margin)
    # ... and the plan priced them on estimates of the true (resting) initial states.
    off = plan.predicted_cost / optimum - 1.0
    assert abs(off) <= PREDICTED_ON_POSES, (plan.predicted_cost, optimum)
    assert landed, separations
    assert seen['dropped'] > 0.05 * (seen['dropped'] + seen['published']), seen
    # Commands flowed (a tracker lands in ~2 s of them: 50 Hz).
    assert min(received.values()) > 20, received
    if kind == 'setpoint':
        _check_setpoints(newest)
    print(f'{kind}/{frame} on poses: plan cost {plan.predicted_cost:.6f} (oracle '
          f'{optimum:.6f}, off {off:+.2e}, margin {margin:.3f}); frames {seen}; '
          f'separations {separations}')


def test_min_command_rate_streams_the_held_command_without_ticks(domain_id, tmp_path):
    """``min_command_rate``: with no tick to command, the held command still streams.

    No /clock under use_sim_time, so no tick commands; yet each agent's held (safe)
    command keeps coming.
    """
    names = list(AGENTS)
    fleet = _fleet(tmp_path, 'velocity', frames.ENU, min_command_rate=5.0)
    world = VehicleWorld(domain_id, 'velocity', frames.ENU, AGENTS, TARGETS,
                         publish_states=False)
    procs = _start(domain_id, tmp_path, fleet, names, sim_time=True)
    try:
        streamed = world.wait_for(
            lambda m: min(len(r) for r in world.received.values()) >= 10, 300)
        received = {a: [msg for _, msg in r] for a, r in world.received.items()}
    finally:
        outputs = _stop(procs)
        world.close()
    assert streamed, {a: len(r) for a, r in received.items()}
    for agent, msgs in received.items():
        # The held command is the safe one (zero velocity), stamped on the node's clock,
        # which reads 0 without a /clock.
        assert all(_vec(m.twist.linear).tolist() == [0.0, 0.0, 0.0] for m in msgs), agent
        assert all(conv.stamp_to_seconds(m.header.stamp) == 0.0 for m in msgs), agent
        assert all(m.header.frame_id == 'map' for m in msgs), agent
    assert 'Traceback' not in ''.join(outputs.values()), outputs


def test_a_user_adapter_that_refuses_the_model_exits_2(domain_id, tmp_path, monkeypatch,
                                                       user_adapter):
    """A user type is checked by its adapter when a node builds it: exit 2 naming both."""
    monkeypatch.setenv('ROS_DOMAIN_ID', str(domain_id))
    path = tmp_path / 'fleet.yaml'
    path.write_text(yaml.safe_dump(
        {'name': 'lab', 'control_period': 0.01,
         'agents': [{'name': 'cf1', 'model': 'quadcopter', 'command_type': user_adapter}],
         'targets': [{'name': 't1', 'model': 'quadcopter', 'goal': [0.0] * 12}]}))
    for node in ('controller_node', 'assignment_node'):
        proc = subprocess.run([sys.executable, '-m', f'dot_assign_ros.nodes.{node}',
                               '--ros-args', '-r', '__ns:=/cf1', '-p', f'fleet:={path}',
                               '-p', 'timing:=live'], capture_output=True, text=True,
                              timeout=120, stdin=subprocess.DEVNULL)
        assert proc.returncode == 2, (node, proc.returncode, proc.stderr)
        assert (f"{node}: agents[cf1].command_type: command_type '{user_adapter}' cannot "
                "carry the inputs of model 'quadcopter': takes point masses, not 12 "
                'states') in proc.stderr, proc.stderr


def test_min_command_rate_fills_a_control_period_longer_than_its_interval(domain_id, tmp_path):
    """A 1 s control period and ``min_command_rate`` 10 Hz: repeats between the ticks.

    Each repeat is the held command as sent (its tick's stamp), so the world hears many
    messages per tick stamp, every stamp a tick (a multiple of the period).
    """
    names = list(AGENTS)
    fleet = _fleet(tmp_path, 'velocity', frames.ENU, min_command_rate=10.0, period=1.0)
    world = VehicleWorld(domain_id, 'velocity', frames.ENU, AGENTS, TARGETS)
    procs = _start(domain_id, tmp_path, fleet, names)
    try:
        streamed = world.wait_for(
            lambda m: min(len(r) for r in world.received.values()) >= 40, 300)
        received = {a: [msg for _, msg in r] for a, r in world.received.items()}
    finally:
        outputs = _stop(procs)
        world.close()
    assert streamed, {a: len(r) for a, r in received.items()}
    for agent, msgs in received.items():
        stamps = [conv.stamp_to_seconds(m.header.stamp) for m in msgs]
        assert np.allclose(stamps, np.round(stamps), rtol=0, atol=1e-6), (agent, stamps)
        # ≥ 40 messages over at most 40 ticks: repeats came (at 10 Hz, about 10 a tick).
        assert len(set(stamps)) < len(stamps) / 2, (agent, stamps)
    assert 'Traceback' not in ''.join(outputs.values()), outputs
