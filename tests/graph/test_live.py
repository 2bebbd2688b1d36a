# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Live timing: the tasking nodes fly a world written here, not sim_node.

The world (:class:`OdometryWorld`) is plain rclpy in the test process: double integrators
publishing ``nav_msgs/Odometry`` at 37 Hz (not a multiple of the 50 Hz control rate) with
stamps on its own clock, applying each agent's newest command from its stamp (zero-order
hold, integrated exactly with the core's ZOH step; the record re-integrated) and targets
regulating to their goals. ``assignment_node`` and ``controller_node --agents ...`` run as real
processes with ``timing:=live`` and a fleet file. Checked: they connect, plan once and
fly every agent onto its target; the world's exact cost from the plan's time is within
5x of the plan's predicted optimum (the controllers' late ticks; see the test); the
same with best-effort publishers and with ``use_sim_time`` and the world's ``/clock``;
live events (a late target, a silent agent, ``~/replan``) re-plan exactly once each;
bad states are dropped, counted, and nothing crashes.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import signal
import subprocess
import sys
import threading
import time

from diagnostic_msgs.msg import DiagnosticArray
from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.core.kinds import Mode
from dot_assign_ros.core.lqt import van_loan, zoh_discretize
from dot_assign_ros.core.planning import Pricing
from dot_assign_ros.ros import qos
from dot_assign_ros.ros.supervisor import backstop_ended
from dot_assign_ros.tools.runner import ros_environment
from geometry_msgs.msg import AccelStamped, PoseStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from ..rosutil import diagnostic_counter, Observer
from ..unit.test_live import _fleet_file, MODEL, PERIOD


STATE_RATE = 37.0                  # Hz the world publishes states at


CLOCK_STEP = 0.004                 # s: the sim-time world's /clock resolution


# ------------------------------------------------------------- the world, in plain rclpy
@dataclass(frozen=True)
class Poses:
    """How :class:`OdometryWorld` is seen by motion capture: PoseStamped only.

    ``noise``: standard deviation (m) of each position coordinate; ``drop``: probability
    that a frame of an entity is not published; ``rate`` (Hz); ``seed`` of the world's rng.
    """

    noise: float = 0.003
    drop: float = 0.1
    rate: float = 120.0
    seed: int = 11

    def measure(self, rng, state, t: float):
        """The PoseStamped of ``state`` at ``t`` (in ``map``), or None if dropped."""
        if rng.random() < self.drop:
            return None
        msg = PoseStamped()
        msg.header.frame_id = 'map'
        msg.header.stamp = conv.to_stamp(t)
        p = state[:3] + self.noise * rng.standard_normal(3)
        msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in p)
        msg.pose.orientation.w = 1.0
        return msg


class OdometryWorld(Observer):
    """Double integrators in plain rclpy (see the module docstring).

    ``agents`` / ``targets``: name → initial state (6,); ``goals``: target → goal (6,).
    ``reliability``: the state publishers' (default QoS is reliable, volatile).
    ``sim_time``: publish ``/clock`` (CLOCK_STEP a wall CLOCK_STEP, or slower) and stamp
    with it.
    ``muted``: entities that do not publish (for now: the test changes the set).
    ``final_states``: publish the state sampled at each 37 Hz grid time only once every
    agent has commanded at or after it (commands act from their stamps, so only then is
    the record up to it final): the states the controllers hear are then exactly what the
    world did, however late the machine delivers messages.
    ``frozen``: nothing moves until :meth:`release` (a world that holds its robots until
    tasked, whatever their velocities say); only with ``final_states`` False.
    ``poses``: a :class:`Poses` (motion capture): publish only ``geometry_msgs/PoseStamped``
    on ``/<name>/pose`` at its rate, the position with seeded white noise and each frame of
    each entity dropped with its probability.
    """

    def __init__(self, domain_id, agents, targets, goals, reliability='reliable',
                 sim_time=False, muted=(), final_states=False, frozen=False, poses=None):
        super().__init__(domain_id, 'test_world')
        node = self.node
        self.x = {a: np.array(s, dtype=float) for a, s in agents.items()}
        self.y = {t: np.array(s, dtype=float) for t, s in targets.items()}
        self.goals = {t: np.array(g, dtype=float) for t, g in goals.items()}
        self.u = {a: np.zeros(3) for a in agents}
        self.segments = {a: [] for a in agents}      # (t0, t1, x0, u) per agent
        self.target_log = {t: [] for t in targets}   # (t, y)
        self.commands = {a: 0 for a in agents}
        self.latencies = []                          # s, command receipt − stamp
        self.stamps = []                             # s, of every command
        self.t_command = {a: -math.inf for a in agents}
        self.newest_stamp = {a: -math.inf for a in agents}
        self.tick_gap = 0.0                          # s, longest between an agent's commands
        self.final_states = final_states
        assert not (frozen and final_states)
        self.frozen = frozen
        self.muted = set(muted)
        self.sim_time = sim_time
        self.poses = poses
        self.rate = STATE_RATE if poses is None else poses.rate
        self.rng = np.random.default_rng(0 if poses is None else poses.seed)
        self.frames = {'published': 0, 'dropped': 0}
        self.t_sim = 1.0 if sim_time else None
        self.lock = threading.Lock()
        pricing = Pricing({MODEL.name: MODEL}, Mode.DIGITAL, PERIOD)
        self.regulator = pricing.regulator(MODEL.name)
        self.lqt = pricing.pair(MODEL.name, MODEL.name)
        profile = QoSProfile(depth=10)                # rclpy's default: reliable, volatile
        if reliability == 'best_effort':
            profile.reliability = ReliabilityPolicy.BEST_EFFORT
        msg_type, topic = (Odometry, 'odom') if poses is None else (PoseStamped, 'pose')
        self.pubs = {n: node.create_publisher(msg_type, f'/{n}/{topic}', profile)
                     for n in [*agents, *targets]}
        for a in agents:
            node.create_subscription(AccelStamped, f'/{a}/cmd',
                                     lambda m, a=a: self._on_command(a, m), 10)
        self.subscribe(DiagnosticArray, '/plan', qos.PLANS)
        self.subscribe(DiagnosticArray, '/diagnostics', 10)
        self.t_last = self.now()
        self.t_start = self.t_last
        self._next_publish = self.t_last
        self._next_sample = self.t_last             # final_states: the next grid time
        for name in self.y:
            self.target_log[name].append((self.t_last, self.y[name].copy()))
        if sim_time:
            self.clock_pub = node.create_publisher(Clock, '/clock', qos.CLOCK)
            node.create_timer(CLOCK_STEP, self._tick_clock)
        else:
            node.create_timer(1.0 / self.rate, self._publish)

    # ----------------------------------------------------------------- clock and physics
    def now(self) -> float:
        if self.sim_time:
            return self.t_sim
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _tick_clock(self):
        """Sim time one CLOCK_STEP on (at most real time), and the states when due."""
        with self.lock:
            self.t_sim = round(self.t_sim + CLOCK_STEP, 9)
            msg = Clock()
            msg.clock = conv.to_stamp(self.t_sim)
        self.clock_pub.publish(msg)
        self._publish()

    def _advance(self, t):
        """Everything to world time ``t``: agents under their held command (exact ZOH)."""
        tau = t - self.t_last
        if tau <= 0:
            return
        if self.frozen:
            self.t_last = t
            return
        Phi, Gamma = zoh_discretize(MODEL, tau)
        for a in self.x:
            self.segments[a].append((self.t_last, t, self.x[a].copy(), self.u[a].copy()))
            self.x[a] = Phi @ self.x[a] + Gamma @ self.u[a]
        E = self.regulator.transition(tau)
        for n in self.y:
            self.y[n] = self.goals[n] + E @ (self.y[n] - self.goals[n])
        self.t_last = t

    def _on_command(self, agent, msg):
        """Apply the command from its stamp: the world has no transport latency.

        The scheduling latency of a loaded 2-core machine (median ≈ 200 ms, worst > 1 s at
        load 12, measured here) would otherwise be what this test measures; the
        benchmarks inject latencies on purpose. The agent's record from the stamp on is
        re-integrated under the new command (states already published stay as sent).
        """
        with self.lock:
            t = self.now()
            self._advance(t)
            u = conv.msg_to_command(msg, MODEL)
            stamp = conv.stamp_to_seconds(msg.header.stamp)
            self.latencies.append(t - stamp)
            self.stamps.append(stamp)
            if self.newest_stamp[agent] > -math.inf:
                self.tick_gap = max(self.tick_gap, stamp - self.newest_stamp[agent])
            self.newest_stamp[agent] = max(self.newest_stamp[agent], stamp)
            segments = self.segments[agent]
            start = min(max(stamp, self.t_command[agent], segments[0][0] if segments else t), t)
            self.t_command[agent] = start
            while segments and segments[-1][0] >= start:
                segments.pop()
            if segments and segments[-1][1] > start:
                s0, _, x0, u0 = segments.pop()
                segments.append((s0, start, x0, u0))
            if segments:
                s0, s1, x0, u0 = segments[-1]
                Phi, Gamma = zoh_discretize(MODEL, s1 - s0)
                x_start = Phi @ x0 + Gamma @ u0
            else:
                x_start = self.x[agent]
            if t > start:
                segments.append((start, t, x_start.copy(), u.copy()))
                Phi, Gamma = zoh_discretize(MODEL, t - start)
                self.x[agent] = Phi @ x_start + Gamma @ u
            self.u[agent] = u
            self.commands[agent] += 1

    def _publish(self):
        with self.lock:
            t = self.now()
            if self.sim_time:                  # states at 37 Hz of sim time
                if t < self._next_publish:
                    return
                self._next_publish = t + 1.0 / self.rate
            self._advance(t)
            for name in self.y:
                self.target_log[name].append((t, self.y[name].copy()))
            states = {**self.x, **self.y}
            if self.final_states:
                final = min(t, *self.newest_stamp.values())
                if final < self._next_sample:
                    return
                period = 1.0 / self.rate
                t = self._next_sample + period * math.floor(
                    (final - self._next_sample) / period)
                self._next_sample = t + period
                states = {**{a: self._agent_at(a, t) for a in self.x},
                          **{n: self._target_at(n, t) for n in self.y}}
            msgs = []
            for name, state in states.items():
                if name in self.muted:
                    continue
                if self.poses is not None:
                    msg = self.poses.measure(self.rng, state, t)
                    self.frames['dropped' if msg is None else 'published'] += 1
                    if msg is not None:
                        msgs.append((name, msg))
                    continue
                msgs.append((name, conv.state_to_odometry(state, MODEL, t, 'map',
                                                          f'{name}/base_link')))
        for name, msg in msgs:
            self.pubs[name].publish(msg)

    def release(self):
        """Let a frozen world move from now on."""
        with self.lock:
            self._advance(self.now())
            self.frozen = False

    # ------------------------------------------------------------------ what happened
    def plans(self):
        return [conv.msg_to_plan(m)[0] for m in list(self.messages.get('/plan', []))]

    def counter(self, node: str, key: str) -> int:
        return diagnostic_counter(self.messages, node, key)

    def cost_since(self, t0: float, assignment: dict, agents, targets) -> tuple:
        """(accrued, remaining), from the world's own record.

        accrued: the exact cost of the assigned pairs from ``t0`` on; remaining: the
        digital LQT's cost-to-go at the end.
        """
        with self.lock:
            segments = {a: list(s) for a, s in self.segments.items()}
            x_end = {a: s.copy() for a, s in self.x.items()}
            y_end = {n: s.copy() for n, s in self.y.items()}
            t_end = self.t_last
        lqt, accrued, remaining = self.lqt, 0.0, 0.0
        for i, j in assignment.items():
            a, n = agents[i], targets[j]
            goal = self.goals[n]
            for s0, s1, x0, u in segments[a]:
                if s1 <= t0:
                    continue
                start = max(s0, t0)
                Phi, Gamma = zoh_discretize(MODEL, start - s0)
                x = Phi @ x0 + Gamma @ u
                y = self._target_at(n, start)
                _, _, W = van_loan(lqt.F, lqt.G, lqt.Q_z, MODEL.R, s1 - start)
                w = np.concatenate([lqt.shifted(x[None], y[None], goal[None])[0], u])
                accrued += float(w @ W @ w)
            remaining += float(lqt.pair_costs(x_end[a][None], y_end[n][None],
                                              goal[None])[0])
            assert t_end >= t0
        return accrued, remaining

    def _agent_at(self, agent, t):
        """The agent's state at ``t`` (≤ now) from its record."""
        for s0, s1, x0, u in reversed(self.segments[agent]):
            if s0 <= t <= s1:
                Phi, Gamma = zoh_discretize(MODEL, t - s0)
                return Phi @ x0 + Gamma @ u
        return self.x[agent].copy()             # t at the record's end (or before it)

    def _target_at(self, name, t):
        """The target's state at ``t`` from the newest logged state before it."""
        log = self.target_log[name]
        t_log, y = max((entry for entry in log if entry[0] <= t), key=lambda e: e[0])
        goal = self.goals[name]
        return goal + self.regulator.transition(t - t_log) @ (y - goal)


def _start(domain_id, tmp_path, fleet_path, agents, *extra, sim_time=False):
    """assignment_node and one controllers process, live, their output in tmp_path."""
    params = ['-p', 'timing:=live', '-p', f'fleet:={fleet_path}', *extra]
    if sim_time:
        params += ['-p', 'use_sim_time:=true']
    argv = {'assignment': ['dot_assign_ros.nodes.assignment_node', '--ros-args', *params],
            'controllers': ['dot_assign_ros.nodes.controller_node', '--agents', *agents,
                            '--ros-args', *params]}
    env = ros_environment(domain_id)
    procs = {}
    for name, args in argv.items():
        with open(tmp_path / f'{name}.log', 'w') as log:
            procs[name] = subprocess.Popen([sys.executable, '-m', *args], env=env,
                                           stdout=log, stderr=subprocess.STDOUT,
                                           stdin=subprocess.DEVNULL)
        procs[name].log = tmp_path / f'{name}.log'
    return procs


def _output(procs) -> dict:
    return {name: proc.log.read_text() for name, proc in procs.items()}


def _stop(procs) -> dict:
    """SIGINT every process; their outputs (each must exit cleanly within 30 s)."""
    for proc in procs.values():
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
    for proc in procs.values():
        try:
            proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    outputs = _output(procs)
    codes = {n: p.returncode for n, p in procs.items()}
    # Exit 1 is clean only from the exit watchdog's backstop, after a DDS teardown hang
    # (README, FAULTS: rclpy/Fast DDS, about one run in a hundred), as for the supervisor.
    unclean = {n: c for n, c in codes.items()
               if c != 0 and not backstop_ended(c, outputs[n])}
    assert not unclean, (codes, {n: o[-3000:] for n, o in outputs.items()})
    return outputs


def _plans_now(world, count, timeout):
    """Wait until /plan has ``count`` plans; all of them."""
    assert world.wait_for(lambda m: len(m.get('/plan', [])) >= count, timeout), \
        [(p.plan_id, p.agents, p.targets) for p in world.plans()]
    return world.plans()


def _world_setup(seed=7):
    rng = np.random.default_rng(seed)
    agents = {a: np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-1, 1, 3)])
              for a in ('cf1', 'uav_2', 'cf3')}
    targets = {t: np.concatenate([rng.uniform(-3, 3, 3), rng.uniform(-0.5, 0.5, 3)])
               for t in ('t1', 't2', 't3')}
    goals = {t: np.concatenate([rng.uniform(-3, 3, 3), np.zeros(3)]) for t in targets}
    return agents, targets, goals


def _separation(world, plan, agents, targets):
    with world.lock:
        return {agents[i]: float(np.linalg.norm(world.x[agents[i]][:3]
                                                - world.y[targets[j]][:3]))
                for i, j in plan.assignment.items()}


def test_no_plan_past_the_deadline_says_why(domain_id, tmp_path):
    """A fleet nobody publishes: the assignment node keeps saying why it does not plan."""
    agents, targets, goals = _world_setup()
    fleet = _fleet_file(tmp_path, list(agents), goals)
    procs = _start(domain_id, tmp_path, fleet, list(agents), '-p', 'plan_deadline:=1.0')
    try:
        said = 'no plan past plan_deadline: 0/3 agents and 0/3 targets heard within ' \
               'agent_timeout 1.0 s (no state heard at all)'
        deadline = time.monotonic() + 180          # imports take minutes at load 20
        while said not in procs['assignment'].log.read_text():
            assert time.monotonic() < deadline and procs['assignment'].poll() is None, \
                _output(procs)
            time.sleep(0.2)
    finally:
        _stop(procs)


@pytest.mark.parametrize('flavour', ['default_qos', 'best_effort', 'sim_time'])
def test_live_nodes_fly_a_plain_odometry_world(domain_id, tmp_path, flavour):
    agents, targets, goals = _world_setup()
    names, target_names = list(agents), list(targets)
    fleet = _fleet_file(tmp_path, names, goals)
    world = OdometryWorld(domain_id, agents, targets, goals,
                          reliability='best_effort' if flavour == 'best_effort' else 'reliable',
                          sim_time=flavour == 'sim_time', final_states=True)
    # agent_timeout: a loaded machine starves the world's publisher for seconds at times.
    # command_delay 0: this world acts on each command from its stamp. Its states come
    # as late as the machine delivers the commands (seconds at load 20), and are exact.
    procs = _start(domain_id, tmp_path, fleet, names, '-p', 'agent_timeout:=30.0',
                   '-p', 'state_timeout:=30.0', '-p', 'command_delay:=0.0',
                   sim_time=flavour == 'sim_time')
    try:
        # Generous: at load 20 both processes took over 120 s to start (imports).
        assert world.wait_for(lambda m: m.get('/plan'), 300), ('no plan', _output(procs))
        plan = world.plans()[0]
        assert sorted(plan.agents) == [0, 1, 2] and sorted(plan.targets) == [0, 1, 2]
        # Fly: every agent onto its target (its LQT settles in ≈ 5 s, slower when the
        # machine is loaded and commands arrive late).
        landed = world.wait_for(
            lambda m: max(_separation(world, plan, names, target_names).values()) < 0.05, 120)
        separation = _separation(world, plan, names, target_names)
        accrued, remaining = world.cost_since(plan.time, plan.assignment, names,
                                              target_names)
        plans = world.plans()
    finally:
        outputs = _stop(procs)
        world.close()
    assert len(plans) == 1, [(p.plan_id, p.time) for p in plans]
    assert landed, separation
    ratio = (accrued + remaining) / plan.predicted_cost
    print(f'{flavour}: cost / predicted optimum = {ratio:.4f}; command latency median '
          f'{1e3 * np.median(world.latencies):.1f} ms, max {1e3 * max(world.latencies):.1f} '
          f'ms; longest gap between ticks {1e3 * world.tick_gap:.0f} ms')
    # The digital optimum is within 1 % of the continuous one, a lower bound for any policy.
    # This world is exact and its states final (final_states), and the controllers carry
    # them exactly to each tick, so transport latency costs nothing; what is left is the
    # controllers' ticks coming late: an agent holds its command until the next tick.
    # So the bound follows the ticks: with every tick within 5 periods of the last, the
    # cost is the optimum's but for start-up (measured 1.05-1.19x, the latter with ticks
    # 220-280 ms apart at load 6); with ticks seconds apart on a loaded machine it only
    # stays bounded (3.07x at load 16). benchmarks/bench_live.py measures the rest.
    bound = 1.3 if world.tick_gap <= 5 * PERIOD else 5.0
    assert 0.98 < ratio < bound, (ratio, world.tick_gap, accrued, remaining,
                                  plan.predicted_cost)
    assert min(world.commands.values()) > 100, world.commands
    # The ticks are the multiples of the control period on the nodes' clock (to 2 µs:
    # float seconds of the epoch are exact to 0.24 µs).
    ticks = np.array(world.stamps) / PERIOD
    assert np.abs(ticks - np.round(ticks)).max() < 1e-4, world.stamps[:10]
    assert 'Traceback' not in ''.join(outputs.values()), outputs


def test_live_events_replan_once_each_and_bad_input_is_dropped(domain_id, tmp_path):
    agents, targets, goals = _world_setup(seed=8)
    names = list(agents)
    fleet = _fleet_file(tmp_path, names, goals)
    world = OdometryWorld(domain_id, agents, targets, goals, muted={'t3'})
    # From the world's own node: a state topic is taken from one node only (another
    # node's states are foreign_publisher drops: tests/graph/test_live_poses.py).
    bad_odom = world.node.create_publisher(Odometry, '/cf1/odom', 10)
    replan = world.node.create_client(Trigger, '/assignment/replan')
    timeout = 4.0                # agent_timeout (s): a loaded machine stalls the world
    procs = _start(domain_id, tmp_path, fleet, names, '-p', f'agent_timeout:={timeout}',
                   '-p', 'plan_deadline:=4.0', '-p', 'state_timeout:=2.0')
    try:
        # t3 is silent: the first plan waits for plan_deadline, then goes without it.
        first = _plans_now(world, 1, 120)[0]
        assert sorted(first.agents) == [0, 1, 2] and sorted(first.targets) == [0, 1]
        # A target first heard late is planned in, once.
        world.muted.discard('t3')
        second = _plans_now(world, 2, 60)[1]
        assert sorted(second.targets) == [0, 1, 2] and sorted(second.agents) == [0, 1, 2]
        # An agent that stops publishing is lost after agent_timeout; the rest re-planned.
        world.muted.add('cf3')
        third = _plans_now(world, 3, 60)[2]
        assert sorted(third.agents) == [0, 1] and sorted(third.targets) == [0, 1, 2]
        # Bad input meanwhile, from the world's node: a NaN, a wrong frame, a stale
        # stamp. Each is dropped and counted by the nodes that hear it; no plan follows.
        with world.lock:
            t, x = world.now(), world.x['cf1'].copy()
        nan = conv.state_to_odometry(x, MODEL, t, 'map')
        nan.pose.pose.position.x = math.nan
        wrong_frame = conv.state_to_odometry(x, MODEL, t, 'odom')
        stale = conv.state_to_odometry(x + 5.0, MODEL, t - 30.0, 'map')
        assert world.wait_for(lambda m: bad_odom.get_subscription_count() >= 2, 30)

        def dropped(node, key):
            return world.counter(node, f'dropped_{key}')

        nodes = ('/assignment', '/cf1/controller')

        def settled(key, quiet=2.5, deadline=30.0):
            """Both nodes' ``key`` counts once unchanged for ``quiet`` s (diagnostics: 1 Hz).

            So no count of an earlier message, still on its way, is taken for this one's.
            """
            counts, since = None, time.monotonic()
            end = since + deadline
            while time.monotonic() < end:
                now = tuple(dropped(n, key) for n in nodes)
                if now != counts:
                    counts, since = now, time.monotonic()
                elif time.monotonic() - since >= quiet:
                    return dict(zip(nodes, counts))
                world.wait_for(lambda m: tuple(dropped(n, key) for n in nodes) != now, 0.2)
            pytest.fail(f'{key} counts still changing after {deadline} s: {counts}')

        def dropped_by_both(msg, key, deadline=30.0):
            """Publish ``msg`` until both nodes have counted one more ``key`` drop.

            The nodes read states newest-only (qos.STATE_LIVE, depth 1): the world's next
            state may supersede a bad one before a node has taken it, unread.
            """
            before = settled(key)
            end = time.monotonic() + deadline
            while time.monotonic() < end:
                bad_odom.publish(msg)
                if world.wait_for(lambda m: all(dropped(n, key) > before[n] for n in nodes),
                                  2.5):
                    return True
            return False
        for msg, key in ((nan, 'bad_state'), (wrong_frame, 'bad_state'),
                         (stale, 'stale_stamp')):
            assert dropped_by_both(msg, key), key
        # Nothing else re-plans (dyn plans at events only) ...
        quiet_until = world.now() + timeout + 1.0
        world.wait_for(lambda m: world.now() > quiet_until, 30)
        assert len(world.plans()) == 3, [(p.plan_id, p.agents) for p in world.plans()]
        # ... but ~/replan does, at once.
        assert replan.wait_for_service(timeout_sec=30)
        future = replan.call_async(Trigger.Request())
        assert world.wait_for(lambda m: future.done(), 30)
        assert future.result().success and future.result().message.startswith('plan 3 '), \
            future.result()
        fourth = _plans_now(world, 4, 30)[3]
        assert sorted(fourth.agents) == [0, 1] and fourth.plan_id == 3
    finally:
        outputs = _stop(procs)
        world.close()
    log = outputs['assignment']
    assert "planning without ['t3']" in log, log
    assert 'target t3 appeared' in log and 'agent cf3 lost' in log, log
    assert '(requested)' in log, log
    assert 'Traceback' not in ''.join(outputs.values()), outputs
