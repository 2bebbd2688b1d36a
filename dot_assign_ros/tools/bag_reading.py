# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A run read back from its bag: its setup (scenario, or inferred) and what was recorded."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import re

import numpy as np

from .. import bag_io
from .. import msg_conversions as conv
from ..core.models import BUILTIN_MODELS, get_model
from ..core.roster import Roster
from ..core.scenario import agent_name, safe_yaml, Scenario, target_name
from ..ros import topics

__all__ = ['AnalysisError', 'Setup', 'Recorded', 'read_bag', 'read_scenario_yaml', 'state_topic']

_ENTITY_TOPIC = re.compile(r'^(agent|target)_(0|[1-9][0-9]*)/(odom|state|cmd|goal)$')


class AnalysisError(ValueError):
    """A bag cannot be analysed (the message says what is missing)."""


@dataclass
class Setup(Roster):
    """The roster a bag's run is read back with: its scenario's, or inferred from the bag.

    A :class:`~dot_assign_ros.core.roster.Roster` (names, counts, ``step_of``) with the
    run's steps and goals, where they came from (``source``) and what was assumed
    (``notes``).
    """

    name: str
    models: dict
    agent_models: list
    target_models: list
    control_period: float
    num_steps: int
    goals: np.ndarray | None
    source: str
    notes: list
    safety_radius: float = 0.0


class Recorded:
    """Everything the analysis takes from the bag, by topic and step."""

    def __init__(self):
        self.scenario_yaml = None
        self.states: dict = {}          # topic → {step: state}
        self.goals: dict = {}           # target → goal
        self.commands: dict = {}        # agent → {step: u}
        self.adopted: list = []         # (adoption step, plan)
        self.plans: list = []           # plans on /plan
        self.events: list = []
        self.summary = None
        self.namespace = ''
        self.clock_ns: list = []
        self.joint_names: dict = {}     # /<entity>/state → first JointState names
        self.counts: dict = {}


def _command(msg, model) -> np.ndarray:
    """u (du,) of an AccelStamped / WrenchStamped (rosbags) message for ``model``."""
    kind = conv.command_message_type(model).__name__
    if kind == 'AccelStamped':
        return conv.point_to_array(msg.accel.linear, 'AccelStamped.accel.linear')
    force = conv.point_to_array(msg.wrench.force, 'WrenchStamped.wrench.force')
    torque = conv.point_to_array(msg.wrench.torque, 'WrenchStamped.wrench.torque')
    return np.concatenate([force[2:], torque])


def _open(path: Path):
    from rosbags.highlevel import AnyReader
    return AnyReader([path])


def _messages(reader, connections):
    """reader.messages over ``connections`` only (AnyReader reads everything for [])."""
    return reader.messages(connections=connections) if connections else iter(())


def _namespace(reader) -> str:
    """The graph namespace of the bag's topics ('' for the root), from the sim's own."""
    for topic in (topics.SCENARIO, topics.SUMMARY, topics.PLAN, topics.CLOCK):
        suffix = '/' + topic.name
        for connection in reader.connections:
            if connection.topic.endswith(suffix):
                return connection.topic[:-len(suffix)]
    return ''


def read_scenario_yaml(path: Path):
    """(scenario YAML or None, graph namespace) of a bag."""
    with _open(path) as reader:
        namespace = _namespace(reader)
        name = topics.SCENARIO.resolve(namespace)
        connections = [c for c in reader.connections if c.topic == name]
        for connection, _, raw in _messages(reader, connections):
            return reader.deserialize(raw, connection.msgtype).data, namespace
    return None, namespace


def _setup_from_scenario(text: str) -> Setup:
    scenario = Scenario.from_dict(safe_yaml(text, "the bag's sim/scenario"))
    return Setup(scenario.name, scenario.models, list(scenario.agent_models),
                 list(scenario.target_models), scenario.control_period, scenario.num_steps,
                 scenario.target_goals, '/sim/scenario', [], scenario.safety_radius)


def _infer_setup(reader, namespace: str) -> Setup:
    """Entities, built-in models and period from topic names, state names and /clock."""
    entities = {'agent': {}, 'target': {}}
    prefix = namespace + '/'
    for connection in reader.connections:
        if not connection.topic.startswith(prefix):
            continue
        match = _ENTITY_TOPIC.match(connection.topic[len(prefix):])
        if match:
            kind, index, leaf = match.group(1), int(match.group(2)), match.group(3)
            entities[kind].setdefault(index, set()).add(leaf)
    if not entities['agent'] or not entities['target']:
        raise AnalysisError('the bag has no /sim/scenario and no /agent_<i> and '
                            '/target_<j> topics to infer the entities from')
    names = {}
    state_topics = [c for c in reader.connections if c.topic.endswith('/state')]
    for connection, _, raw in _messages(reader, state_topics):
        if connection.topic not in names:
            names[connection.topic] = tuple(reader.deserialize(raw, connection.msgtype).name)
    by_names = {tuple(get_model(m).state_names): m for m in BUILTIN_MODELS}
    point_mass = by_names.get(conv.POINT_MASS_STATES)

    def model_of(kind, index):
        topic = topics.STATE.resolve(namespace, entity=f'{kind}_{index}')
        if topic in names:
            if names[topic] not in by_names:
                raise AnalysisError(f'{topic} names states {names[topic]} of no built-in model '
                                    'and the bag has no /sim/scenario')
            return by_names[names[topic]]
        return point_mass

    clock = []
    for connection, _, raw in _messages(
            reader, [c for c in reader.connections
                     if c.topic == topics.CLOCK.resolve(namespace)]):
        clock.append(bag_io.message_stamp_ns(connection.msgtype, raw))
    if len(clock) < 2:
        raise AnalysisError('the bag has no /sim/scenario and too little /clock to find the '
                            'control period')
    period = float(np.median(np.diff(np.array(sorted(clock), dtype=np.int64)))) / 1e9
    agents = [model_of('agent', i) for i in range(max(entities['agent']) + 1)]
    targets = [model_of('target', j) for j in range(max(entities['target']) + 1)]
    models = {m: get_model(m) for m in set(agents + targets)}
    steps = int(round((max(clock) - min(clock)) / 1e9 / period))
    return Setup('(inferred)', models, agents, targets, period, steps, None, 'inferred',
                 ['no /sim/scenario: models inferred from state names as built-ins with '
                  f'their built-in parameters, control period {period!r} s from /clock'])


def read_bag(path: Path, setup_text: str | None, namespace: str) -> tuple[Setup, Recorded]:
    rec = Recorded()
    rec.namespace = namespace
    with _open(path) as reader:
        setup = (_setup_from_scenario(setup_text) if setup_text is not None
                 else _infer_setup(reader, namespace))
        period = setup.control_period
        models = setup.models
        kinds = {}
        for i, name in enumerate(setup.agent_models):
            model = models[name]
            kinds[state_topic(namespace, agent_name(i), model)] = ('state', model)
            kinds[topics.CMD.resolve(namespace, agent=agent_name(i))] = ('cmd', model, i)
        for j, name in enumerate(setup.target_models):
            model = models[name]
            kinds[state_topic(namespace, target_name(j), model)] = ('state', model)
            kinds[topics.GOAL.resolve(namespace, target=target_name(j))] = ('goal', model, j)
        kinds.update({topic.resolve(namespace): (kind,) for topic, kind in (
            (topics.PLAN, 'plan'), (topics.ACTIVE_PLAN, 'adopted'), (topics.EVENTS, 'event'),
            (topics.SUMMARY, 'summary'), (topics.CLOCK, 'clock'))})
        rec.counts = {c.topic: c.msgcount for c in reader.connections}
        wanted = [c for c in reader.connections if c.topic in kinds]
        for connection, _, raw in _messages(reader, wanted):
            kind = kinds[connection.topic]
            if kind[0] == 'clock':
                rec.clock_ns.append(bag_io.message_stamp_ns(connection.msgtype, raw))
                continue
            msg = reader.deserialize(raw, connection.msgtype)
            try:
                if kind[0] == 'state':
                    step = conv.stamp_to_step(msg.header.stamp, period)
                    rec.states.setdefault(connection.topic, {})[step] = \
                        _state(msg, kind[1])
                elif kind[0] == 'cmd':
                    step = conv.stamp_to_step(msg.header.stamp, period)
                    rec.commands.setdefault(kind[2], {})[step] = _command(msg, kind[1])
                elif kind[0] == 'goal':
                    rec.goals[kind[2]] = _state(msg, kind[1])
                elif kind[0] == 'plan':
                    rec.plans.append(conv.msg_to_plan(msg)[0])
                elif kind[0] == 'adopted':
                    step = conv.stamp_to_step(msg.header.stamp, period)
                    rec.adopted.append((step, conv.msg_to_plan(msg)[0]))
                elif kind[0] == 'event':
                    rec.events.append(conv.msg_to_event(msg))
                elif kind[0] == 'summary':
                    rec.summary = conv.msg_to_summary(msg)
            except conv.ConversionError as err:
                raise AnalysisError(f'{connection.topic}: {err}') from None
    return setup, rec


def state_topic(namespace: str, entity: str, model) -> str:
    """The topic that carries ``entity``'s exact state for its model."""
    topic = topics.ODOM if conv.odometry_is_exact(model) else topics.STATE
    return topic.resolve(namespace, entity=entity)


def _state(msg, model) -> np.ndarray:
    if hasattr(msg, 'pose'):
        return conv.odometry_to_state(msg, model)
    return conv.joint_state_to_state(msg, model)
