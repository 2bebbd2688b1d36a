# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""markers_node: what a user watches in RViz or Foxglove, for any world.

Subscribes to every entity's state topic and to ``/plan`` and publishes, throttled to
``marker_rate`` (a few Hz), one ``visualization_msgs/MarkerArray`` on ``markers`` in
``world_frame`` (REP-105 ``map``): a sphere per agent (namespace ``agents``, id = its
index), a cube per target (``targets``, id = its index), their names (``labels``, id =
index for agents, n + index for targets) and one line list from each agent to its
assigned target (``assignment``, id 0). With the scenario's ``safety_radius`` r > 0, a
red line list joins the agents of every pair that came closer than r since the last frame
(``separation``, id 0; deleted while there is none): judged among the states of one
stamp (:class:`core.separation.CloseSightings`), so a pair inside for a single step is
shown for a frame. An entity silent for ``stale_after`` wall seconds (lost, captured, or a
world that stopped) has its markers deleted. It works in lockstep and live mode alike: it
only listens.
"""

from __future__ import annotations

import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Point
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from visualization_msgs.msg import Marker, MarkerArray

from .. import msg_conversions as conv
from ..core.separation import CloseSightings
from ..ros import parameter_schema, topics
from ..ros.channels import StateChannel
from ..ros.diagnostics import DropCounter
from ..ros.parameters import declare, scenario_of
from ..ros.process import run_nodes, RunEnd

__all__ = ['MarkersNode', 'markers_msg', 'main']

AGENT_COLOR = (0.15, 0.45, 0.95, 1.0)
TARGET_COLOR = (0.95, 0.3, 0.15, 1.0)
LINE_COLOR = (0.2, 0.8, 0.3, 0.8)
CLOSE_COLOR = (1.0, 0.1, 0.1, 1.0)


def _marker(ns, marker_id, kind, frame, stamp, color=(1.0, 1.0, 1.0, 1.0), scale=1.0):
    marker = Marker(ns=ns, id=marker_id, type=kind, action=Marker.ADD)
    marker.header.frame_id, marker.header.stamp = frame, stamp
    marker.pose.orientation.w = 1.0
    marker.scale.x = marker.scale.y = marker.scale.z = float(scale)
    marker.color.r, marker.color.g, marker.color.b, marker.color.a = color
    return marker


def markers_msg(frame: str, stamp, agents: dict, targets: dict, assignment: dict,
                num_agents: int, gone=(), scale: float = 0.5,
                close_pairs=None) -> MarkerArray:
    """The MarkerArray of one frame.

    ``agents`` / ``targets``: index → (name, position (3,) m) of the entities heard
    from; ``assignment``: agent index → target index (lines drawn where both are
    known); ``gone``: (kind, index) pairs, kind 'agent' or 'target', whose markers are
    deleted. ``scale``: marker size (m). ``close_pairs``: agent index pairs (a, b) too
    close, joined by red lines (``separation``) where both are known; an empty list
    deletes that marker, None (no safety radius) leaves it out.
    """
    out = MarkerArray()
    for side, ns, kind, color, entities, offset in (
            ('agent', 'agents', Marker.SPHERE, AGENT_COLOR, agents, 0),
            ('target', 'targets', Marker.CUBE, TARGET_COLOR, targets, num_agents)):
        for index, (name, position) in sorted(entities.items()):
            body = _marker(ns, index, kind, frame, stamp, color, scale)
            body.pose.position = Point(x=float(position[0]), y=float(position[1]),
                                       z=float(position[2]))
            label = _marker('labels', offset + index, Marker.TEXT_VIEW_FACING, frame, stamp,
                            scale=scale)
            label.pose.position = Point(x=body.pose.position.x, y=body.pose.position.y,
                                        z=body.pose.position.z + 1.5 * scale)
            label.text = name
            out.markers += [body, label]
        for gone_side, index in gone:
            if gone_side == side:
                for gone_ns, gone_id in ((ns, index), ('labels', offset + index)):
                    marker = _marker(gone_ns, gone_id, kind, frame, stamp)
                    marker.action = Marker.DELETE
                    out.markers.append(marker)
    lines = _marker('assignment', 0, Marker.LINE_LIST, frame, stamp, LINE_COLOR, 0.2 * scale)
    for agent, target in sorted(assignment.items()):
        if agent in agents and target in targets:
            lines.points += [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                             for p in (agents[agent][1], targets[target][1])]
    out.markers.append(lines)
    if close_pairs is not None:
        close = _marker('separation', 0, Marker.LINE_LIST, frame, stamp, CLOSE_COLOR,
                        0.3 * scale)
        for a, b in close_pairs:
            if a in agents and b in agents:
                close.points += [Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
                                 for p in (agents[a][1], agents[b][1])]
        if not close.points:
            close.action = Marker.DELETE
        out.markers.append(close)
    return out


class MarkersNode(Node):
    """The viewer's node (see module docstring)."""

    def __init__(self, **kwargs):
        super().__init__('markers', **kwargs)
        self.parameters = parameters = declare(self, parameter_schema.MARKERS)
        self.scenario = sc = scenario_of(parameters)
        self.world_frame = parameters['world_frame']
        rate = parameters['marker_rate']
        self.stale_after = parameters['stale_after']
        self.scale = parameters['marker_scale']
        self.drops = DropCounter(self.get_logger())
        self.heard: dict = {}             # ('agent'|'target', index) → (position, wall s)
        self.stamp = None                 # the newest state stamp (s): the world's time base
        self.assignment: dict = {}
        self.plan_key = None
        self.shown: set = set()
        self.sightings = CloseSightings(sc.safety_radius)
        # A viewer must match any publisher of states: best effort + volatile is
        # compatible with every reliability and durability a world may offer.
        for side, names, model_names in (('agent', sc.agent_names, sc.agent_models),
                                         ('target', sc.target_names, sc.target_models)):
            for index, (name, model_name) in enumerate(zip(names, model_names)):
                channel = StateChannel(sc.models[model_name])
                channel.subscribe(self, channel.topic.relative(entity=name),
                                  lambda msg, key=(side, index), c=channel:
                                  self._on_state(key, c, msg), qos_profile_sensor_data)
        self.create_subscription(DiagnosticArray, topics.PLAN.name, self._on_plan,
                                 topics.PLAN.profile)
        self.pub = self.create_publisher(MarkerArray, topics.MARKERS.name,
                                         topics.MARKERS.profile)
        self.run_end = RunEnd(self)
        self.create_timer(1.0 / rate, self._publish)

    def _on_state(self, key, channel, msg):
        try:
            state, stamp = channel.to_state(msg, self.world_frame)
        except conv.ConversionError as err:
            self.drops.drop('bad_state', f'{key[0]}_{key[1]}: {err}')
            return
        position, seconds = channel.model.positions(state), conv.stamp_to_seconds(stamp)
        self.heard[key] = (position, time.monotonic())
        self.stamp = max(self.stamp or 0.0, seconds)
        if key[0] == 'agent':
            self.sightings.hear(key[1], position, seconds)

    def _on_plan(self, msg):
        try:
            plan, _ = conv.msg_to_plan(msg)
        except conv.ConversionError as err:
            self.drops.drop('bad_plan', str(err))
            return
        if self.plan_key is None or (plan.time, plan.plan_id) >= self.plan_key:
            self.plan_key = (plan.time, plan.plan_id)
            self.assignment = dict(plan.assignment)

    def _publish(self):
        if self.stamp is None:
            return
        sc, now = self.scenario, time.monotonic()
        fresh = {key for key, (_, heard) in self.heard.items()
                 if now - heard <= self.stale_after}
        entities = {'agent': {}, 'target': {}}
        for side, index in fresh:
            names = sc.agent_names if side == 'agent' else sc.target_names
            entities[side][index] = (names[index], self.heard[(side, index)][0])
        gone = self.shown - fresh
        self.shown = fresh
        for side, index in gone:
            if side == 'agent':
                self.sightings.forget(index)
        close = self.sightings.take() if sc.safety_radius > 0 else None
        self.pub.publish(markers_msg(self.world_frame, conv.to_stamp(self.stamp),
                                     entities['agent'],
                                     entities['target'], self.assignment, sc.num_agents,
                                     sorted(gone), self.scale, close))


def main(args=None):
    return run_nodes('markers_node', lambda nodes: nodes.append(MarkersNode()), args,
                     done=lambda nodes: bool(nodes[0].run_end))


if __name__ == '__main__':
    sys.exit(main())
