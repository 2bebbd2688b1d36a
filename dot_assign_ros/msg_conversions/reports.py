# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Plans, the sim's status, events and the run summary as ``diagnostic_msgs/DiagnosticArray``.

Readable with ``ros2 topic echo``, common_interfaces only. Numbers are written with
``repr()``, so floats round-trip exactly; a bad message raises
:class:`~.motion.ConversionError` naming the key and the value.
"""

from __future__ import annotations

import math
import re

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np

from .motion import ConversionError, to_stamp
from ..core import kinds
from ..core.kinds import EntityStatus, EventKind, Policy
from ..core.run import RunEvent, RunSummary
from ..core.scenario import agent_name, target_name
from ..core.world import WorldStatus

PLAN_STATUS = 'plan'
SIM_STATUS = 'sim'
SUMMARY_STATUS = 'summary'
CAPTURE_STATUS = 'capture'
ENTITY_PREFIXES = ('agent', 'target')
INACTIVE_STATUSES = tuple(s.value for s in EntityStatus if s != EntityStatus.ACTIVE)
"""Entity statuses a sim status message lists (every entity not listed is 'active')."""

_INDEX = re.compile(r'(0|[1-9][0-9]*)')


def _key_values(values: dict) -> list:
    return [KeyValue(key=str(k), value=_format(v)) for k, v in values.items()]


def _format(value) -> str:
    if isinstance(value, (float, np.floating)):
        return repr(float(value))  # repr(np.float64(x)) is 'np.float64(x)' in numpy 2
    if isinstance(value, np.integer):
        return str(int(value))
    if isinstance(value, (list, tuple)):
        return ','.join(_format(v) for v in value)
    return str(value)


def _values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def _text(values: dict, key: str, where: str) -> str:
    try:
        return values[key]
    except KeyError:
        raise ConversionError(f'{where}: missing value {key!r}') from None


def _float(values: dict, key: str, where: str, allow_inf: bool = False,
           allow_nan: bool = False) -> float:
    """The float of ``values[key]``: finite unless ``allow_inf`` / ``allow_nan``."""
    text = _text(values, key, where)
    try:
        value = float(text)
    except ValueError:
        raise ConversionError(f'{where}: value {key!r} = {text!r} is not a number') \
            from None
    if (math.isnan(value) and not allow_nan) or (math.isinf(value) and not allow_inf):
        raise ConversionError(f'{where}: value {key!r} is {value}')
    return value


def _int(values: dict, key: str, where: str) -> int:
    """The whole number ≥ 0 of ``values[key]``."""
    text = _text(values, key, where)
    try:
        value = int(text)
    except ValueError:
        raise ConversionError(f'{where}: value {key!r} = {text!r} is not an integer') \
            from None
    if value < 0:
        raise ConversionError(f'{where}: value {key!r} is {value}, must be >= 0')
    return value


def _whole_numbers(values: dict, key: str, where: str) -> list:
    """The comma-separated whole numbers ≥ 0 of ``values[key]``."""
    text = _text(values, key, where)
    return [_int({key: part}, key, where) for part in text.split(',') if part]


def _indices(values: dict, key: str, where: str, prefix: str) -> list:
    return [entity_index(name, prefix) for name in _text(values, key, where).split(',')
            if name]


def _head(msg, name: str, kind: str) -> dict:
    """The values of status 0 of ``msg``, which must be named ``name``."""
    if not msg.status:
        raise ConversionError(f'DiagnosticArray has no status; a {kind} message has '
                              f'status[0] named {name!r}')
    if msg.status[0].name != name:
        raise ConversionError(f'DiagnosticArray.status[0].name is {msg.status[0].name!r}, '
                              f'must be {name!r} for a {kind} message')
    return _values(msg.status[0])


def entity_index(name: str, prefix: str) -> int:
    """Index i of an entity named ``<prefix>_<i>`` (i written as ``str(i)``).

    ConversionError for any other name (``'robot_3'``, ``'agent_x'``, ``'agent_01'``).
    """
    head, _, tail = str(name).rpartition('_')
    if head != prefix or not _INDEX.fullmatch(tail):
        raise ConversionError(f'entity name {name!r} is not of the form {prefix}_<index>')
    return int(tail)


def plan_to_msg(plan, target_models: list, only_agent: int | None = None) -> DiagnosticArray:
    """A core Plan as a DiagnosticArray (``/plan``; with ``only_agent``, one agent's target).

    Status 0 (name ``plan``) holds the plan's totals; each further status is
    one agent (name ``agent_<i>``, message = its target's name, '' if none, and for an
    assigned agent the values ``target_model`` = ``target_models[j]`` and
    ``predicted_cost``). ``Plan.extra`` is not sent. The header carries the
    ``solver`` and, for a sparse solve, its certificate (``dual_objective``,
    ``worst_reduced_cost``, ``gap_bound``, ``pricing_rounds``).
    """
    msg = DiagnosticArray()
    msg.header.stamp = to_stamp(plan.time)
    header = DiagnosticStatus(level=DiagnosticStatus.OK, name=PLAN_STATUS,
                              message=f'{plan.policy} plan {plan.plan_id}')
    header.values = _key_values({
        'policy': plan.policy, 'plan_id': plan.plan_id, 'time': float(plan.time),
        'valid_until': float(plan.valid_until), 'predicted_cost': float(plan.predicted_cost),
        'cost_matrix_time': float(plan.cost_matrix_time),
        'solve_time': float(plan.solve_time), 'solver': plan.solver,
        **{key: (int(value) if key == 'pricing_rounds' else float(value))
           for key, value in plan.certificate.items()},
        'agents': [agent_name(i) for i in plan.agents],
        'targets': [target_name(j) for j in plan.targets],
        'unassigned_targets': [target_name(j) for j in plan.unassigned_targets]})
    msg.status.append(header)
    agents = plan.agents if only_agent is None else [only_agent]
    for i in agents:
        j = plan.assignment.get(i)
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=agent_name(i),
                                  message='' if j is None else target_name(j))
        if j is not None:
            status.values = _key_values({'target_model': target_models[j],
                                         'predicted_cost': float(plan.pair_costs[i])})
        msg.status.append(status)
    return msg


def msg_to_plan(msg: DiagnosticArray):
    """Inverse of :func:`plan_to_msg`: a core Plan (per-agent messages give one agent).

    Returns ``(plan, target_models)`` with ``target_models`` mapping target
    index → model name for the assigned targets. Every float is bit-exact;
    ``valid_until`` may be inf, the other floats must be finite.
    """
    from ..core.planning import Plan
    where = 'plan'
    values = _head(msg, PLAN_STATUS, where)
    policy = _text(values, 'policy', where)
    if policy not in kinds.values(Policy):
        raise ConversionError(f"plan: value 'policy' = {policy!r} is not one of "
                              f'{", ".join(kinds.values(Policy))}')
    assignment, pair_costs, target_models = {}, {}, {}
    for status in msg.status[1:]:
        agent = entity_index(status.name, 'agent')
        if status.message:
            target = entity_index(status.message, 'target')
            assignment[agent] = target
            agent_values = _values(status)
            pair_costs[agent] = _float(agent_values, 'predicted_cost', status.name)
            target_models[target] = _text(agent_values, 'target_model', status.name)
    plan = Plan(policy=policy, time=_float(values, 'time', where),
                agents=_indices(values, 'agents', where, 'agent'),
                targets=_indices(values, 'targets', where, 'target'),
                assignment=assignment,
                unassigned_targets=_indices(values, 'unassigned_targets', where, 'target'),
                predicted_cost=_float(values, 'predicted_cost', where), pair_costs=pair_costs,
                cost_matrix_time=_float(values, 'cost_matrix_time', where),
                solve_time=_float(values, 'solve_time', where),
                plan_id=_int(values, 'plan_id', where),
                valid_until=_float(values, 'valid_until', where, allow_inf=True),
                solver=_text(values, 'solver', where), certificate=_certificate(values, where))
    return plan, target_models


#: A sparse plan's certificate in the plan header (all or none of them).
CERTIFICATE_KEYS = ('dual_objective', 'worst_reduced_cost', 'gap_bound', 'pricing_rounds')


def _certificate(values: dict, where: str) -> dict:
    if not any(key in values for key in CERTIFICATE_KEYS):
        return {}
    out = {key: _float(values, key, where) for key in CERTIFICATE_KEYS[:3]}
    out['pricing_rounds'] = _int(values, 'pricing_rounds', where)
    return out


def sim_status_to_msg(status: WorldStatus) -> DiagnosticArray:
    """The world's per-step status (``sim/status``): time, next event, inactive entities.

    Only entities that are not active are listed (status name = entity,
    message = 'captured' / 'lost' / 'removed' / 'pending'), keeping the
    message small for large swarms.
    """
    msg = DiagnosticArray()
    msg.header.stamp = to_stamp(status.time)
    head = DiagnosticStatus(level=DiagnosticStatus.OK, name=SIM_STATUS,
                            message=f'step {status.step}')
    head.values = _key_values({'step': status.step, 'time': float(status.time),
                               'next_event_time': float(status.next_event_time),
                               'agents': len(status.agent_status),
                               'targets': len(status.target_status)})
    msg.status.append(head)
    for prefix, statuses in (('agent', status.agent_status),
                             ('target', status.target_status)):
        for index, state in enumerate(statuses):
            if state != EntityStatus.ACTIVE:
                msg.status.append(DiagnosticStatus(level=DiagnosticStatus.STALE,
                                                   name=f'{prefix}_{index}',
                                                   message=str(state)))
    return msg


def msg_to_sim_status(msg: DiagnosticArray) -> WorldStatus:
    """Inverse of :func:`sim_status_to_msg`: a :class:`WorldStatus`, floats bit-exact."""
    where = 'sim status'
    values = _head(msg, SIM_STATUS, where)
    tables = {'agent': [EntityStatus.ACTIVE] * _int(values, 'agents', where),
              'target': [EntityStatus.ACTIVE] * _int(values, 'targets', where)}
    for status in msg.status[1:]:
        prefix = status.name.rpartition('_')[0]
        if prefix not in ENTITY_PREFIXES:
            raise ConversionError(f'sim status: entity name {status.name!r} is not of the '
                                  'form agent_<index> or target_<index>')
        table = tables[prefix]
        index = entity_index(status.name, prefix)
        if index >= len(table):
            raise ConversionError(f'sim status names {status.name!r} beyond the '
                                  f'{len(table)} {prefix}s')
        if status.message not in INACTIVE_STATUSES:
            raise ConversionError(f'sim status: {status.name} is {status.message!r}, not one '
                                  f'of {", ".join(INACTIVE_STATUSES)}')
        table[index] = EntityStatus(status.message)
    return WorldStatus(step=_int(values, 'step', where), time=_float(values, 'time', where),
                       next_event_time=_float(values, 'next_event_time', where,
                                              allow_inf=True),
                       agent_status=tuple(tables['agent']),
                       target_status=tuple(tables['target']))


def event_to_msg(event: RunEvent) -> DiagnosticArray:
    """One capture / loss / removal / appearance (``sim/events``).

    One status, named after the agent (else the target), message = the kind, level
    WARN for 'lost'; values ``event``, ``time`` and ``agent`` / ``target`` names.
    """
    msg = DiagnosticArray()
    msg.header.stamp = to_stamp(event.time)
    name = agent_name(event.agent) if event.agent is not None else target_name(event.target)
    status = DiagnosticStatus(level=DiagnosticStatus.WARN if event.kind == EventKind.LOST
                              else DiagnosticStatus.OK, name=name, message=str(event.kind))
    status.values = _key_values(_event_values(event))
    msg.status.append(status)
    return msg


def _event_values(event: RunEvent) -> dict:
    values = {'event': str(event.kind), 'time': float(event.time)}
    if event.agent is not None:
        values['agent'] = agent_name(event.agent)
    if event.target is not None:
        values['target'] = target_name(event.target)
    return values


def msg_to_event(msg: DiagnosticArray) -> RunEvent:
    """Inverse of :func:`event_to_msg`."""
    if not msg.status:
        raise ConversionError('DiagnosticArray has no status; an event message has one')
    return _event_from(_values(msg.status[0]), 'event')


def _event_from(values: dict, where: str) -> RunEvent:
    kind = _text(values, 'event', where)
    if kind not in kinds.values(EventKind):
        raise ConversionError(f"{where}: value 'event' = {kind!r} is not one of "
                              f'{", ".join(kinds.values(EventKind))}')
    time_s = _float(values, 'time', where)
    agent = entity_index(values['agent'], 'agent') if 'agent' in values else None
    target = entity_index(values['target'], 'target') if 'target' in values else None
    if agent is None and target is None:
        raise ConversionError(f'{where} {kind!r} names neither an agent nor a target')
    return RunEvent(EventKind(kind), time_s, agent, target)


_SUMMARY_TEXT = ('scenario', 'policy', 'mode', 'timing')
_SUMMARY_INTS = ('agents', 'targets', 'steps', 'switches', 'plans', 'dropped_messages')
_SUMMARY_FLOATS = ('duration', 'total_cost', 'predicted_optimum', 'remaining_cost',
                   'assignment_time', 'wall_time', 'real_time_factor', 'stepping_wall_time',
                   'steps_per_second', 'sim_lag_median', 'sim_lag_max',
                   'command_age_median', 'command_age_max')

#: Optional in a summary (older ones lack them): key → the value a missing one reads as.
_SUMMARY_SEPARATION = {'safety_radius': 0.0, 'min_separation': math.nan,
                       'separation_violations': 0, 'filtered_commands': 0,
                       'infeasible_commands': 0}


def summary_to_msg(summary: RunSummary) -> DiagnosticArray:
    """The run's :class:`RunSummary` (``sim/summary``).

    Status 0 (name ``summary``) holds the scalars (floats with repr), the lost and
    removed agents' names and the final assignment (``agent_i:target_j`` pairs);
    status ``agent_<i>`` holds ``cumulative_cost`` = ``agent_costs[i]``; each capture
    is a further status named ``capture`` with the event's values.
    """
    msg = DiagnosticArray()
    msg.header.stamp = to_stamp(summary.duration)
    head = DiagnosticStatus(level=DiagnosticStatus.OK, name=SUMMARY_STATUS, message='done')
    values = {key: getattr(summary, key) for key in
              _SUMMARY_TEXT + _SUMMARY_INTS + _SUMMARY_FLOATS}
    values['late_commands'] = summary.late_commands
    values.update({key: getattr(summary, key) for key in _SUMMARY_SEPARATION})
    values['captures'] = len(summary.captures)
    values['lost_agents'] = [agent_name(i) for i in summary.lost_agents]
    values['removed_agents'] = [agent_name(i) for i in summary.removed_agents]
    values['final_assignment'] = [f'{agent_name(a)}:{target_name(j)}'
                                  for a, j in sorted(summary.final_assignment.items())]
    values['plan_ids'] = [int(k) for k in summary.plan_ids]
    head.values = _key_values(values)
    msg.status.append(head)
    for i, cost in enumerate(summary.agent_costs):
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=agent_name(i), message='')
        status.values = _key_values({'cumulative_cost': float(cost)})
        msg.status.append(status)
    for capture in summary.captures:
        status = DiagnosticStatus(level=DiagnosticStatus.OK, name=CAPTURE_STATUS,
                                  message=str(capture.kind))
        status.values = _key_values(_event_values(capture))
        msg.status.append(status)
    return msg


def msg_to_summary(msg: DiagnosticArray) -> RunSummary:
    """Inverse of :func:`summary_to_msg`.

    Every number bit-exact (inf and nan kept, so a diverged run still reports).
    """
    where = 'summary'
    values = _head(msg, SUMMARY_STATUS, where)
    fields = {key: _text(values, key, where) for key in _SUMMARY_TEXT}
    fields.update({key: _int(values, key, where) for key in _SUMMARY_INTS})
    fields.update({key: _float(values, key, where, allow_inf=True, allow_nan=True)
                   for key in _SUMMARY_FLOATS})
    # Absent from the summaries of runs recorded before it was counted.
    fields['late_commands'] = (_int(values, 'late_commands', where)
                               if 'late_commands' in values else 0)
    for key, default in _SUMMARY_SEPARATION.items():   # absent before separation was measured
        if key in values:
            fields[key] = (_int(values, key, where) if isinstance(default, int)
                           else _float(values, key, where, allow_inf=True, allow_nan=True))
    fields['lost_agents'] = _indices(values, 'lost_agents', where, 'agent')
    fields['removed_agents'] = _indices(values, 'removed_agents', where, 'agent')
    assignment = {}
    for pair in _text(values, 'final_assignment', where).split(','):
        if pair:
            agent, _, target = pair.partition(':')
            assignment[entity_index(agent, 'agent')] = entity_index(target, 'target')
    fields['final_assignment'] = assignment
    fields['plan_ids'] = _whole_numbers(values, 'plan_ids', where)
    costs, captures = [], []
    for k, status in enumerate(msg.status[1:], start=1):
        if status.name == CAPTURE_STATUS:
            captures.append(_event_from(_values(status), f'summary: status[{k}]'))
            continue
        if status.name != agent_name(len(costs)) or captures:
            raise ConversionError(f'summary: status[{k}].name is {status.name!r}, '
                                  f'expected {agent_name(len(costs))!r}')
        costs.append(_float(_values(status), 'cumulative_cost', status.name,
                            allow_inf=True, allow_nan=True))
    if len(captures) != _int(values, 'captures', where):
        raise ConversionError(f"summary: value 'captures' is {values['captures']}, but "
                              f'{len(captures)} capture statuses follow')
    return RunSummary(**fields, agent_costs=costs, captures=captures)
