# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Live timing on worlds of real vehicles' interfaces, written here (issue 23, command side).

Each world (:class:`VehicleWorld`) is plain rclpy in the test process, like
:class:`tests.graph.test_live.OdometryWorld`, but with the physics and the command message
of a kind of vehicle (OdometryWorld's exact re-integration of a command record is the double
integrator's under ``AccelStamped``; these take other commands):

* ``velocity``: a velocity-controlled vehicle, p' = v, v' = (v_cmd − v)/τ, taking
  ``TwistStamped`` (Gazebo's multicopter velocity controller, a mobile base); the fleet
  describes it as a user model with velocity inputs;
* ``setpoint``: a flight stack that tracks ``MultiDOFJointTrajectory`` full-state setpoints
  with its own PD controller (MAVROS, rotors_simulator), point 0 extrapolated from its stamp;
* ``accel``: a double integrator taking ``AccelStamped`` (today's), held from receipt;
* ``user``: a tracker of position and velocity setpoints in a user's message (here a
  ``nav_msgs/Odometry``, as Crazyswarm2's ``FullState``), mapped by a user adapter that a
  real distribution registers through its entry point, found by the nodes' processes.

Each publishes full ``nav_msgs/Odometry`` states at 37 Hz, in ENU or (``frame: ned``) NED,
and takes its commands in the same frame. ``assignment_node`` and ``controllers`` run as
real processes. Checked: they plan once, on the optimal pairs (the oracle: every
permutation's LQT cost from the initial states, in ENU), with the predicted cost of the ENU
oracle whatever the world's frame, and land every agent on its target. And
``min_command_rate``: a controller with no clock to tick on still streams its held command.
"""

from __future__ import annotations

import itertools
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
from dot_assign_ros.core.models import get_model
from dot_assign_ros.core.planning import Pricing
from dot_assign_ros.ros import qos
from geometry_msgs.msg import AccelStamped, TwistStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from trajectory_msgs.msg import MultiDOFJointTrajectory
import yaml

from .test_live import _start, _stop, STATE_RATE
from ..rosutil import Observer

PERIOD = 0.02                       # control period (s)
TAU = 0.1                           # s: the velocity vehicle's lag
KP, KD = 25.0, 10.0                 # the setpoint world's own tracker (1/s², 1/s)
DT = 0.001                          # s: the worlds' integration step
LANDED = 0.05                       # m: an agent on its target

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


def _vec(v) -> np.ndarray:
    return np.array([v.x, v.y, v.z])


class VehicleWorld(Observer):
    """Vehicles of one ``kind`` (see the module docstring) in ``frame`` (enu or ned).

    ``agents``: name → initial position (3,), at rest; ``targets``: name → position, at
    rest on their goals. Positions are given in ENU and kept in the world's own frame.
    ``publish_states``: False for a world that only listens to commands.
    """

    def __init__(self, domain_id, kind, frame, agents, targets, publish_states=True):
        super().__init__(domain_id, 'test_world')
        node = self.node
        self.kind, self.frame = kind, frame
        to_world = frames.AXES if frame == frames.NED else np.eye(3)
        self.p = {a: to_world @ np.array(p, dtype=float) for a, p in agents.items()}
        self.v = {a: np.zeros(3) for a in agents}
        self.targets = {t: to_world @ np.array(p, dtype=float) for t, p in targets.items()}
        self.command = {a: None for a in agents}        # (receipt s, stamp s, message)
        self.received = {a: [] for a in agents}          # (monotonic s, message)
        self.lock = threading.Lock()
        self.t_last = self.now()
        self.pubs = {n: node.create_publisher(Odometry, f'/{n}/odom', 10)
                     for n in [*agents, *targets]}
        msg_type = COMMANDS[kind][1]
        for a in agents:
            node.create_subscription(msg_type, f'/{a}/cmd',
                                     lambda m, a=a: self._on_command(a, m), 10)
        self.subscribe(DiagnosticArray, '/plan', qos.PLANS)
        if publish_states:
            node.create_timer(1.0 / STATE_RATE, self._publish)

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _on_command(self, agent, msg):
        with self.lock:
            t = self.now()
            self._advance(t)
            self.command[agent] = (t, conv.stamp_to_seconds(msg.header.stamp), msg)
            self.received[agent].append((time.monotonic(), msg))

    def _acceleration(self, agent, t) -> np.ndarray:
        """The agent's acceleration at ``t`` under its newest command (world frame)."""
        held = self.command[agent]
        p, v = self.p[agent], self.v[agent]
        if held is None:
            return -v / TAU if self.kind == 'velocity' else np.zeros(3)
        _, stamp, msg = held
        if self.kind == 'velocity':
            return (_vec(msg.twist.linear) - v) / TAU
        if self.kind == 'accel':
            return _vec(msg.accel.linear)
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
        """Everything to world time ``t`` (semi-implicit Euler steps of DT)."""
        while self.t_last < t:
            h = min(DT, t - self.t_last)
            for a in self.p:
                self.v[a] = self.v[a] + h * self._acceleration(a, self.t_last)
                self.p[a] = self.p[a] + h * self.v[a]
            self.t_last += h

    def _publish(self):
        with self.lock:
            t = self.now()
            self._advance(t)
            states = {**{a: np.concatenate([self.p[a], self.v[a]]) for a in self.p},
                      **{n: np.concatenate([p, np.zeros(3)]) for n, p in self.targets.items()}}
            msgs = [(n, conv.state_to_odometry(s, _POINT_MASS, t, 'map', f'{n}/base_link'))
                    for n, s in states.items()]
        for name, msg in msgs:
            self.pubs[name].publish(msg)

    def plans(self):
        return [conv.msg_to_plan(m)[0] for m in list(self.messages.get('/plan', []))]

    def separations(self, plan, agents, targets) -> dict:
        with self.lock:
            return {agents[i]: float(np.linalg.norm(self.p[agents[i]]
                                                    - self.targets[targets[j]]))
                    for i, j in plan.assignment.items()}


#: How the worlds write their point-mass states as Odometry.
_POINT_MASS = get_model('double_integrator')


def _fleet(tmp_path, kind, frame, min_command_rate=0.0, period=PERIOD):
    """The fleet file of a world of ``kind`` in ``frame`` (goals written in that frame)."""
    model = 'velocity_drone' if kind == 'velocity' else 'gentle_di'
    to_world = frames.AXES if frame == frames.NED else np.eye(3)
    data = {'name': f'{kind}_{frame}', 'control_period': period, 'frame': frame,
            **({'replan_period': period} if period > 0.1 else {}),
            'models': {'velocity_drone': VELOCITY_MODEL, 'gentle_di': GENTLE_DI},
            'agents': [{'name': a, 'model': model, 'command_topic': f'{a}/cmd',
                        'command_type': COMMANDS[kind][0],
                        **({'min_command_rate': min_command_rate} if min_command_rate
                           else {})} for a in AGENTS],
            'targets': [{'name': t, 'model': model,
                         'goal': [*(to_world @ np.array(p)).tolist(), 0.0, 0.0, 0.0]}
                        for t, p in TARGETS.items()]}
    path = tmp_path / 'fleet.yaml'
    path.write_text(yaml.safe_dump(data))
    return path


def _oracle(tmp_path, kind):
    """(assignment, cost): the optimal pairs from the initial states (ENU), by brute force."""
    fleet = fleet_from_dict(yaml.safe_load(_fleet(tmp_path, kind, frames.ENU).read_text()))
    pricing = Pricing(fleet.models, Mode.DIGITAL, PERIOD)
    lqt = pricing.pair(fleet.agent_models[0], fleet.target_models[0])
    x = np.array([[*p, 0.0, 0.0, 0.0] for p in AGENTS.values()])
    goals = np.array([m.goal for m in fleet.targets])
    cost = np.array([[lqt.pair_costs(x[i][None], goals[j][None], goals[j][None])[0]
                      for j in range(len(goals))] for i in range(len(x))])
    best = min(itertools.permutations(range(len(goals))),
               key=lambda perm: sum(cost[i, j] for i, j in enumerate(perm)))
    return dict(enumerate(best)), float(sum(cost[i, j] for i, j in enumerate(best)))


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


@pytest.mark.parametrize('kind, frame', [('velocity', 'enu'), ('setpoint', 'enu'),
                                         ('setpoint', 'ned'), ('accel', 'ned'),
                                         ('velocity', 'ned'), ('user', 'enu')])
def test_live_nodes_fly_vehicles_of_each_command_type(domain_id, tmp_path, user_adapter, kind,
                                                      frame):
    names, target_names = list(AGENTS), list(TARGETS)
    assignment, optimum = _oracle(tmp_path, kind)
    fleet = _fleet(tmp_path, kind, frame)
    world = VehicleWorld(domain_id, kind, frame, AGENTS, TARGETS)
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
        received = {a: len(r) for a, r in world.received.items()}
        with world.lock:
            newest = {a: r[-1][1] for a, r in world.received.items()}
    finally:
        outputs = _stop(procs)
        world.close()
    assert len(plans) == 1, [(p.plan_id, p.time) for p in plans]
    assert plan.assignment == assignment, (plan.assignment, assignment)
    # The agents held still until the plan: its predicted cost is the ENU oracle's, in
    # either frame (the NED states were converted in exactly).
    assert abs(plan.predicted_cost - optimum) <= 1e-6 * optimum, (plan.predicted_cost, optimum)
    assert landed, separations
    assert min(received.values()) > 50, received
    if kind == 'setpoint':
        # While the policy flies: point 0 when the command acts, then 5 look-ahead points
        # of the closed loop, a control period apart.
        for agent, msg in newest.items():
            assert msg.joint_names == [agent], msg.joint_names
            after = [p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec
                     for p in msg.points]
            assert np.allclose(after, PERIOD * np.arange(6), atol=1e-9), (agent, after)
    print(f'{kind}/{frame}: plan cost {plan.predicted_cost:.6f} (oracle {optimum:.6f}); '
          f'separations {separations}')
    assert 'Traceback' not in ''.join(outputs.values()), outputs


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
