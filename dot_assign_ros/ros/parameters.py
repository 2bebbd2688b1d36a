# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Declaring a node's parameters from its schema (:mod:`ros.parameter_schema`).

:func:`declare` makes every declaration of a node and checks every value;
:func:`on_set_parameters` validates the run-time ones. What the scenario parameters
name (``scenario``, ``agents``, ``targets``, ``seed``, ``fleet``) is built here:
:func:`scenario_of`, :func:`fleet_of_values`, :func:`command_delay_of`.
"""

from __future__ import annotations

import functools

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult

from .parameter_schema import declared, TIMING
from ..core.scenario import builtin_scenario, BUILTIN_SCENARIOS, load_scenario

__all__ = ['descriptor', 'declare', 'on_set_parameters', 'scenario_of', 'fleet_of_values',
           'command_delay_of']


def descriptor(parameter) -> ParameterDescriptor:
    """The rclpy descriptor of a schema entry.

    Read-only unless ``run_time`` (``ros2 param set`` is refused: it would report success
    and change nothing); the choices or range as ``additional_constraints``. rclpy types
    the parameter by its default (it ignores a descriptor's type).
    """
    return ParameterDescriptor(description=parameter.description,
                               additional_constraints=parameter.constraints,
                               read_only=not parameter.run_time)


def declare(node, schema) -> dict:
    """Declare ``schema``'s parameters on ``node``; their checked values, by name.

    ``timing`` first, if the schema has it: the entries of the other timing are not
    declared. A value outside its choices or range raises ParameterError (a ValueError,
    exit 2 in :func:`process.run_nodes`) naming the parameter and the value.
    """
    values = {}
    timing = None
    if any(p.name == TIMING.name for p in schema):
        values[TIMING.name] = timing = _declare(node, TIMING)
    for parameter in declared(schema, timing):
        if parameter.name not in values:
            values[parameter.name] = _declare(node, parameter)
    return values


def _declare(node, parameter):
    value = node.declare_parameter(parameter.name, parameter.default,
                                   descriptor(parameter)).value
    return parameter.check(value)


def on_set_parameters(node, schema, apply, check=None) -> None:
    """Validate and apply changes of ``schema``'s run-time parameters; all or none.

    A change is refused (logged, and the reason returned to the caller) if outside the
    entry's choices or range, or if ``check(name, value)`` returns a problem; else
    ``apply(changes)`` takes the dict of new values. rclpy itself refuses read-only
    parameters and type changes. Call it after :func:`declare` (rclpy runs these
    callbacks on declarations too).
    """
    run_time = {p.name: p for p in schema if p.run_time}

    def callback(parameters):
        changes = {}
        for change in parameters:
            parameter = run_time.get(change.name)
            if parameter is None:
                continue
            problem = parameter.problem(change.value) or (
                check(change.name, change.value) if check is not None else None)
            if problem:
                node.get_logger().warning(f'refused parameter change: {problem}')
                return SetParametersResult(successful=False, reason=problem)
            changes[change.name] = change.value
        if changes:
            apply(changes)
            node.get_logger().info(f'parameters changed: {changes}')
        return SetParametersResult(successful=True)
    node.add_on_set_parameters_callback(callback)


def scenario_of(values: dict):
    """The Scenario the scenario parameters name; None if ``scenario`` is ''."""
    scenario = values['scenario']
    if not scenario:
        return None
    if scenario in BUILTIN_SCENARIOS:
        return builtin_scenario(scenario, values['agents'], values['targets'] or None,
                                values['seed'])
    return _load_cached(scenario)


def command_delay_of(values: dict, period: float) -> float:
    """``command_delay`` (s); < 0 (the default) means one ``period``.

    The time from a controller's tick to the world holding its command: the controllers
    compensate it (:class:`core.live.LiveController`), and the assignment node carries
    each agent's state under the commands it heard, each held from its stamp + this delay.
    Give both nodes the same value.
    """
    command_delay = values['command_delay']
    return period if command_delay < 0 else float(command_delay)


def fleet_of_values(values: dict):
    """The Fleet to task: the ``fleet`` file's, else the one the scenario implies.

    (:func:`core.fleet.fleet_of`).
    """
    from ..core.fleet import fleet_of, load_fleet
    path = values['fleet']
    scenario = scenario_of(values)
    if path:
        return load_fleet(path)
    if scenario is None:
        raise ValueError('parameters fleet and scenario are both empty: name one')
    return fleet_of(scenario)


@functools.lru_cache(maxsize=4)
def _load_cached(path: str):
    # Many controller nodes share one process and one scenario file.
    return load_scenario(path)
