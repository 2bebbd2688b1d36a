# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""markers_node: a real subscriber gets MarkerArrays with the right markers and ids.

The world is plain publishers (default and best-effort QoS); silent entities go.
"""

from __future__ import annotations

import os
import subprocess
import sys

from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.core.planning import Pricing
from dot_assign_ros.core.run import optimal_plan
from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.core.world import World
from dot_assign_ros.ros import qos
import numpy as np
import pytest

from ..rosutil import Observer


def _types():
    from diagnostic_msgs.msg import DiagnosticArray
    from nav_msgs.msg import Odometry
    from visualization_msgs.msg import MarkerArray
    return DiagnosticArray, Odometry, MarkerArray


def test_markers_node_shows_a_world_of_plain_publishers(domain_id, tmp_path):
    from rclpy.qos import qos_profile_sensor_data, QoSProfile
    DiagnosticArray, Odometry, MarkerArray = _types()
    sc = builtin_scenario('double_integrator', 2, seed=4)
    path = tmp_path / 'scenario.yaml'
    sc.to_yaml(path)
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    log = open(tmp_path / 'markers.log', 'w')
    proc = subprocess.Popen([sys.executable, '-m', 'dot_assign_ros.nodes.markers_node',
                             '--ros-args', '-p', f'scenario:={path}', '-p', 'marker_rate:=10.0',
                             '-p', 'stale_after:=1.0'],
                            env=env, stdout=log, stderr=subprocess.STDOUT)
    world = Observer(domain_id, 'world')
    try:
        world.subscribe(MarkerArray, '/markers', QoSProfile(depth=10))
        # Agents on default QoS (reliable, volatile), targets best effort like PX4's bridge.
        pubs = {name: world.publisher(Odometry, f'/{name}/odom', QoSProfile(depth=10))
                for name in sc.agent_names}
        pubs.update({name: world.publisher(Odometry, f'/{name}/odom', qos_profile_sensor_data)
                     for name in sc.target_names})
        world.publisher(DiagnosticArray, '/plan', qos.PLANS).publish(conv.plan_to_msg(
            _plan(sc), sc.target_models))
        positions = {name: np.array([float(k), 2.0 * k, 0.5]) for k, name in
                     enumerate(sc.agent_names + sc.target_names)}
        silent = set()

        def publish_world(_messages=None):
            for name, pub in pubs.items():
                if name not in silent:
                    state = np.concatenate([positions[name], np.zeros(3)])
                    pub.publish(conv.state_to_odometry(state, sc.models['double_integrator'],
                                                       1.0e9 + 0.25, 'map', f'{name}/base_link'))
            return False

        def complete(messages):
            publish_world()
            return any(_ids(m, 'agents') == {0, 1} and _ids(m, 'targets') == {0, 1}
                       and len(_lines(m)) == 4 for m in messages['/markers'])
        assert world.wait_for(complete, 60.0), open(log.name).read()[-2000:]
        full = next(m for m in world.messages['/markers'] if len(_lines(m)) == 4)
        agent_0 = next(m for m in full.markers if m.ns == 'agents' and m.id == 0)
        assert (agent_0.pose.position.x, agent_0.pose.position.y) == (0.0, 0.0)
        assert full.markers[0].header.frame_id == 'map'
        assert conv.stamp_to_seconds(full.markers[0].header.stamp) == pytest.approx(1e9 + 0.25)
        plan = _plan(sc)
        line_ends = {(p.x, p.y) for p in _lines(full)}
        target_0 = positions[sc.target_names[plan.assignment[0]]]
        assert (target_0[0], target_0[1]) in line_ends
        # agent_1 falls silent: its markers are deleted, the others stay.
        silent.add('agent_1')
        count = len(world.messages['/markers'])

        def agent_1_gone(messages):
            publish_world()
            return any(('agents', 1) in _deleted(m) for m in messages['/markers'][count:])
        assert world.wait_for(agent_1_gone, 30.0)
    finally:
        world.close()
        proc.terminate()
        code = proc.wait(20)
        log.close()
    assert code == 0, open(log.name).read()[-2000:]


def _plan(sc):
    pricing = Pricing(sc.models, 'digital', sc.control_period)
    world = World(sc, pricing)
    return optimal_plan(pricing, world.plan_inputs())


def _ids(msg, ns):
    from visualization_msgs.msg import Marker
    return {m.id for m in msg.markers if m.ns == ns and m.action == Marker.ADD}


def _deleted(msg):
    from visualization_msgs.msg import Marker
    return {(m.ns, m.id) for m in msg.markers if m.action == Marker.DELETE}


def _lines(msg):
    return [p for m in msg.markers if m.ns == 'assignment' for p in m.points]
