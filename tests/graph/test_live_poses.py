# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Live timing on poses only, and one publisher per state topic (issue 23).

The world is test_live's :class:`OdometryWorld`, plain rclpy in the test process, seen as
motion capture sees it (:class:`Poses`): ``geometry_msgs/PoseStamped`` only, at 120 Hz (not
a multiple of the 50 Hz control rate), 3 mm of seeded noise on each coordinate and 10 % of
the frames dropped; the agents take ``AccelStamped``. ``assignment_node`` and
``controller_node --agents ...`` run as real processes with a fleet whose members have
``state_type: geometry_msgs/msg/PoseStamped``: each estimates every member with its
Kalman filter (:mod:`core.estimation`). Checked: the nodes plan once, on the pairs that
are optimal for the world's true states at the plan's time, and land every agent on its
target; a second publisher (another process publishing ``nav_msgs/Odometry`` at
x = 500 m on an agent's state topic) is dropped, counted, given its own ``/diagnostics``
status naming it, and the run does not notice; bad poses (NaN, an older stamp, a wrong
frame) are counted drops and nothing crashes.
"""

from __future__ import annotations

import itertools
import math
import subprocess
import sys
import textwrap
import time

from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.tools.runner import ros_environment
from geometry_msgs.msg import PoseStamped
import numpy as np
import pytest

from .test_live import (_output, _separation, _start, _stop, _world_setup, OdometryWorld,
                        Poses)
from ..unit.test_live import _fleet_file

POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'


def _pose_fleet(tmp_path, names, goals, noise):
    """The fleet of the pose world: every member's state topic ``<name>/pose``."""
    return _fleet_file(tmp_path, names, goals, member=lambda n: {
        'state_topic': f'{n}/pose', 'state_type': POSE_STAMPED,
        'measurement_noise': {'position': noise}})


def _optimal_pairs(world, t, names, target_names):
    """(assignment, margin) optimal for the world's true states at ``t``.

    margin: the second-best assignment's cost over the best's, minus 1.
    """
    with world.lock:
        x = np.array([world._agent_at(a, t) for a in names])
        y = np.array([world._target_at(n, t) for n in target_names])
    goals = np.array([world.goals[n] for n in target_names])
    cost = world.lqt.cost_matrix(x, y, goals)
    totals = sorted((sum(cost[i, j] for i, j in enumerate(p)), p)
                    for p in itertools.permutations(range(len(target_names))))
    best, second = totals[0], totals[1]
    return dict(enumerate(best[1])), second[0] / best[0] - 1.0


def _fly(world, procs, names, target_names):
    """Wait for the plan and the landing; (plan, landed, separation)."""
    # Generous: at load 20 both processes took over 120 s to start (imports).
    assert world.wait_for(lambda m: m.get('/plan'), 300), ('no plan', _output(procs))
    plan = world.plans()[0]
    landed = world.wait_for(
        lambda m: max(_separation(world, plan, names, target_names).values()) < 0.05, 120)
    return plan, landed, _separation(world, plan, names, target_names)


def test_pose_only_world_is_planned_on_optimal_pairs_and_flown_home(domain_id, tmp_path):
    # Seed 39: one assignment is optimal by over 15 % whenever in 0-15 s the plan comes.
    agents, targets, goals = _world_setup(seed=39)
    names, target_names = list(agents), list(targets)
    fleet = _pose_fleet(tmp_path, names, goals, 0.003)
    world = OdometryWorld(domain_id, agents, targets, goals, final_states=True,
                          poses=Poses(noise=0.003, drop=0.1, rate=120.0))
    procs = _start(domain_id, tmp_path, fleet, names, '-p', 'agent_timeout:=30.0',
                   '-p', 'state_timeout:=30.0', '-p', 'command_delay:=0.0')
    try:
        plan, landed, separation = _fly(world, procs, names, target_names)
        optimal, margin = _optimal_pairs(world, plan.time, names, target_names)
        accrued, remaining = world.cost_since(plan.time, plan.assignment, names,
                                              target_names)
        plans = world.plans()
        frames = dict(world.frames)
    finally:
        outputs = _stop(procs)
        world.close()
    assert len(plans) == 1, [(p.plan_id, p.time) for p in plans]
    # The world's pairs are clearly optimal (so estimates a few mm off cannot flip them).
    assert margin > 0.05, margin
    assert plan.assignment == optimal, (plan.assignment, optimal, margin)
    assert landed, separation
    assert frames['dropped'] > 0.05 * (frames['dropped'] + frames['published']), frames
    ratio = (accrued + remaining) / plan.predicted_cost
    print(f'poses (3 mm, 10 % dropped, 120 Hz): cost / predicted optimum = {ratio:.4f}; '
          f'frames {frames}; optimal-pair margin {margin:.3f}')
    assert ratio > 0.9, ratio                  # the predicted optimum bounds it from below
    assert 'Traceback' not in ''.join(outputs.values()), outputs


# The separate process: Odometry for cf1 at x = 500 m, from a node of its own.
_INTRUDER = textwrap.dedent("""
    import time
    import rclpy
    from nav_msgs.msg import Odometry
    rclpy.init()
    node = rclpy.create_node('intruder')
    pub = node.create_publisher(Odometry, '/cf1/odom', 10)
    end = time.monotonic() + float(__import__('sys').argv[1])
    while time.monotonic() < end:
        msg = Odometry()
        msg.header.frame_id, msg.child_frame_id = 'map', 'cf1/base_link'
        now = node.get_clock().now().to_msg()
        msg.header.stamp = now
        msg.pose.pose.position.x = 500.0
        msg.pose.pose.orientation.w = 1.0
        pub.publish(msg)
        time.sleep(1 / 75)
    node.destroy_node()
    rclpy.shutdown()
""")


def _foreign_status(world, node, topic):
    """The message of ``node``'s /diagnostics status for ``topic``, or None."""
    for msg in list(world.messages.get('/diagnostics', [])):
        for status in msg.status:
            if status.name == f'{node}: {topic}':
                return status.message
    return None


@pytest.mark.parametrize('source', ['first_heard', 'state_publisher'])
def test_a_second_publisher_on_a_state_topic_is_dropped_and_flagged(domain_id, tmp_path,
                                                                    source):
    """An intruder on /cf1/odom is dropped, counted and flagged; the run does not notice.

    It starts after the plan (the world was heard first), or, with the fleet naming
    ``state_publisher: /test_world``, before the nodes start.
    """
    agents, targets, goals = _world_setup()
    names, target_names = list(agents), list(targets)
    named = source == 'state_publisher'
    fleet = _fleet_file(tmp_path, names, goals,
                        member=(lambda n: {'state_publisher': '/test_world'}) if named else None)
    world = OdometryWorld(domain_id, agents, targets, goals, final_states=True)
    intruder = None

    def intrude():
        with open(tmp_path / 'intruder.log', 'w') as log:
            return subprocess.Popen([sys.executable, '-c', _INTRUDER, '90'],
                                    env=ros_environment(domain_id), stdout=log,
                                    stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL)
    if named:
        intruder = intrude()
    procs = _start(domain_id, tmp_path, fleet, names, '-p', 'agent_timeout:=30.0',
                   '-p', 'state_timeout:=30.0', '-p', 'command_delay:=0.0')
    nodes = ('/assignment', '/cf1/controller')
    try:
        # The plan is made on the world's states only.
        assert world.wait_for(lambda m: m.get('/plan'), 300), ('no plan', _output(procs))
        if not named:
            intruder = intrude()
        flagged = world.wait_for(
            lambda m: all(world.counter(n, 'dropped_foreign_publisher') > 20
                          and _foreign_status(world, n, '/cf1/odom') for n in nodes), 180)
        plan = world.plans()[0]
        landed = world.wait_for(
            lambda m: max(_separation(world, plan, names, target_names).values()) < 0.05, 120)
        separation = _separation(world, plan, names, target_names)
        counts = {n: world.counter(n, 'dropped_foreign_publisher') for n in nodes}
        statuses = {n: _foreign_status(world, n, '/cf1/odom') for n in nodes}
        plans = world.plans()
    finally:
        if intruder is not None:
            intruder.kill()
            intruder.wait()
        outputs = _stop(procs)
        world.close()
    assert flagged, (counts, statuses, outputs['assignment'][-3000:])
    for node in nodes:
        assert statuses[node] == "foreign publishers ['/intruder']", statuses
    # Unaffected: one plan, every agent home (an intruder's 500 m would have flung cf1).
    assert len(plans) == 1, [(p.plan_id, p.time) for p in plans]
    assert landed, separation
    assert 'a second publisher on /cf1/odom: /intruder' in outputs['assignment']
    assert 'Traceback' not in ''.join(outputs.values()), outputs


def test_bad_poses_are_counted_drops(domain_id, tmp_path):
    agents, targets, goals = _world_setup(seed=8)
    names = list(agents)
    fleet = _pose_fleet(tmp_path, names, goals, 0.003)
    world = OdometryWorld(domain_id, agents, targets, goals,
                          poses=Poses(noise=0.003, drop=0.1, rate=120.0))
    # From the world's own node: the one publisher the nodes take cf1's poses from.
    bad = world.node.create_publisher(PoseStamped, '/cf1/pose', 10)
    procs = _start(domain_id, tmp_path, fleet, names, '-p', 'agent_timeout:=30.0',
                   '-p', 'state_timeout:=30.0')
    nodes = ('/assignment', '/cf1/controller')

    def dropped(node, key):
        return world.counter(node, f'dropped_{key}')

    def settled(key, quiet=2.5, deadline=30.0):
        """Both nodes' ``key`` counts once unchanged for ``quiet`` s (diagnostics: 1 Hz)."""
        counts, since = None, time.monotonic()
        end = since + deadline
        while time.monotonic() < end:
            now = tuple(dropped(n, key) for n in nodes)
            if now != counts:
                counts, since = now, time.monotonic()
            elif time.monotonic() - since >= quiet:
                return dict(zip(nodes, counts))
            world.wait_for(lambda m: tuple(dropped(n, key) for n in nodes) != now, 0.2)
        raise AssertionError(f'{key} counts still changing after {deadline} s: {counts}')

    def dropped_by_both(make, key, deadline=60.0):
        """Publish ``make()`` until both nodes have counted one more ``key`` drop."""
        before = settled(key)
        end = time.monotonic() + deadline
        while time.monotonic() < end:
            bad.publish(make())
            if world.wait_for(lambda m: all(dropped(n, key) > before[n] for n in nodes),
                              2.5):
                return True
        return False

    def pose(t, frame='map', x=0.0):
        msg = PoseStamped()
        msg.header.frame_id, msg.header.stamp = frame, conv.to_stamp(t)
        msg.pose.position.x = x
        msg.pose.orientation.w = 1.0
        return msg
    try:
        assert world.wait_for(lambda m: m.get('/plan'), 300), ('no plan', _output(procs))
        results = {
            'nan': dropped_by_both(lambda: pose(world.now(), x=math.nan), 'bad_state'),
            'wrong frame': dropped_by_both(lambda: pose(world.now(), frame='odom'),
                                           'bad_state'),
            'older stamp': dropped_by_both(lambda: pose(world.now() - 5.0, x=50.0),
                                           'stale_stamp')}
        alive = {n: p.poll() for n, p in procs.items()}
        plans = world.plans()
    finally:
        outputs = _stop(procs)
        world.close()
    assert all(results.values()), results
    assert alive == {n: None for n in procs}, alive
    assert len(plans) == 1, [(p.plan_id, p.time) for p in plans]
    log = outputs['assignment']
    assert 'PoseStamped.pose.position.x is nan' in log, log[-3000:]
    assert "PoseStamped.header.frame_id is 'odom', expected 'map'" in log, log[-3000:]
    assert 'Traceback' not in ''.join(outputs.values()), outputs
