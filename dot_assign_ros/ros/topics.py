# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The graph's topics, in one table: relative name, type, QoS, publisher → subscribers.

Names are relative: a node resolves them in the graph's namespace (its own, or for a
controller in ``<graph>/agent_<i>`` its parent's), so ``dot-assign run --namespace
swarm_a`` moves the whole graph under ``/swarm_a``. ``{agent}``, ``{target}`` and
``{entity}`` stand for entity names. docs/TOPICS.md's topic table is :func:`markdown_table`
(``tests/unit/test_topics.py`` compares them).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ['Topic', 'TABLE', 'CLOCK', 'ODOM', 'STATE', 'GOAL', 'CMD', 'ASSIGNED_TARGET',
           'PLAN', 'SIM_STATUS', 'ACTIVE_PLAN', 'EVENTS', 'SUMMARY', 'SCENARIO', 'READY',
           'DIAGNOSTICS', 'MARKERS', 'graph_namespace', 'resolve_topic', 'markdown_table']


@dataclass(frozen=True)
class Topic:
    """One row of the table.

    ``name`` is relative to the graph namespace (absolute only for ``/diagnostics``,
    which ROS tools expect there); ``types`` the ROS type names it may carry (a
    per-model choice when several); ``qos`` the name of a profile in :mod:`qos`.
    """

    name: str
    types: tuple
    qos: str
    publisher: str
    subscribers: str
    note: str = ''

    @property
    def profile(self):
        """The rclpy QoSProfile (imported here: the bag analysis reads names without ROS)."""
        from . import qos
        return getattr(qos, self.qos)

    def relative(self, **names) -> str:
        """The name with its entity filled in (``agent='agent_0'`` for ``CMD``)."""
        return self.name.format(**names)

    def resolve(self, namespace: str = '', **names) -> str:
        """The fully qualified name in graph ``namespace`` ('' or '/' for the root)."""
        name = self.relative(**names)
        if name.startswith('/'):
            return name
        return f'{namespace.rstrip("/")}/{name}'


CLOCK = Topic('clock', ('rosgraph_msgs/msg/Clock',), 'CLOCK', 'sim',
              'nodes with `use_sim_time` (remapped from `/clock`)')
ODOM = Topic('{entity}/odom', ('nav_msgs/msg/Odometry',), 'STATE', 'sim',
             'controllers, assignment')
STATE = Topic('{entity}/state', ('sensor_msgs/msg/JointState',), 'STATE', 'sim',
              'controllers, assignment', 'models Odometry cannot hold exactly')
GOAL = Topic('{target}/goal', ('nav_msgs/msg/Odometry', 'sensor_msgs/msg/JointState'),
             'LATCHED', 'sim', 'controllers, assignment', "the target's state type")
CMD = Topic('{agent}/cmd', ('geometry_msgs/msg/AccelStamped', 'geometry_msgs/msg/WrenchStamped'),
            'COMMAND', 'controller', 'sim',
            'double integrator: in `map`; quadcopter: in `<agent>/base_link`, force.z = thrust '
            'f_t, torque = τ')
ASSIGNED_TARGET = Topic('{agent}/assigned_target', ('diagnostic_msgs/msg/DiagnosticArray',),
                        'LATCHED', 'assignment', 'controller')
PLAN = Topic('plan', ('diagnostic_msgs/msg/DiagnosticArray',), 'PLANS', 'assignment',
             'sim, runner, recorder')
SIM_STATUS = Topic('sim/status', ('diagnostic_msgs/msg/DiagnosticArray',), 'LATCHED', 'sim',
                   'assignment')
ACTIVE_PLAN = Topic('sim/active_plan', ('diagnostic_msgs/msg/DiagnosticArray',), 'LATCHED',
                    'sim', 'a restarted assignment node')
EVENTS = Topic('sim/captures', ('diagnostic_msgs/msg/DiagnosticArray',), 'EVENTS', 'sim',
               'runner, recorder', 'captures, losses, removals, appearances')
SUMMARY = Topic('sim/summary', ('diagnostic_msgs/msg/DiagnosticArray',), 'LATCHED', 'sim',
                'runner')
SCENARIO = Topic('sim/scenario', ('std_msgs/msg/String',), 'LATCHED', 'sim',
                 'recorder, analysis', 'the scenario as YAML')
READY = Topic('sim/ready', ('std_msgs/msg/String',), 'EVENTS', 'runner, recorder', 'sim',
              'start barrier')
DIAGNOSTICS = Topic('/diagnostics', ('diagnostic_msgs/msg/DiagnosticArray',), 'DIAGNOSTICS',
                    'every node, 1 Hz', 'ROS tools',
                    "sim's separation status also at once when the pairs inside the safety "
                    'radius change')

MARKERS = Topic('markers', ('visualization_msgs/msg/MarkerArray',), 'DIAGNOSTICS', 'markers',
                'RViz, Foxglove', 'agents, targets, assignment lines, close pairs; 5 Hz')

TABLE = (CLOCK, ODOM, STATE, GOAL, CMD, ASSIGNED_TARGET, PLAN, SIM_STATUS, ACTIVE_PLAN,
         EVENTS, SUMMARY, SCENARIO, READY, DIAGNOSTICS, MARKERS)


def graph_namespace(node_namespace: str, levels: int = 0) -> str:
    """The graph's namespace, ``/a/b`` or '' for the root, ``levels`` up from a node's.

    The node's namespace may have its leading slash or not.
    """
    namespace = '/' + node_namespace.strip('/') if node_namespace.strip('/') else ''
    for _ in range(levels):
        namespace = namespace.rpartition('/')[0]
    return namespace


def resolve_topic(name: str, namespace: str) -> str:
    """A fleet topic's fully qualified name.

    Absolute as given, relative in ``namespace`` (the graph's, '' for the root), so remapping rules
    match it as usual.
    """
    return name if name.startswith('/') else f'{namespace.rstrip("/")}/{name}'


def _qos_text(profile) -> str:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    reliability = ('reliable' if profile.reliability == ReliabilityPolicy.RELIABLE
                   else 'best effort')
    durability = ('transient local' if profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                  else 'volatile')
    return f'{reliability}, {durability}, depth {profile.depth}'


def markdown_table() -> str:
    """The topic table of docs/TOPICS.md, from :data:`TABLE`."""
    rows = ['| topic (in the graph namespace) | type | publisher → subscribers | QoS |',
            '|---|---|---|---|']
    for topic in TABLE:
        name = topic.name.replace('{', '<').replace('}', '>')
        types = ' or '.join(f'`{t.replace("/msg/", "/")}`' for t in topic.types)
        if topic.note:
            types += f' ({topic.note})'
        rows.append(f'| `{name}` | {types} | {topic.publisher} → {topic.subscribers} | '
                    f'{_qos_text(topic.profile)} |')
    return '\n'.join(rows)
