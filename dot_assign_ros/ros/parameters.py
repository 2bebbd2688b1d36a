# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The parameters every node of the graph shares, and the checks of one parameter.

Each node declares the same scenario parameters, so one ``--params-file`` (or
``-p scenario:=...``) configures the whole graph:

* ``scenario`` (string): a scenario YAML path, or a built-in model name
  (``double_integrator``, ``quadcopter``) for the paper's experiment;
* ``agents``, ``targets``, ``seed`` (int): size and seed of a built-in scenario.
"""

from __future__ import annotations

import functools
import math

from rcl_interfaces.msg import ParameterDescriptor

from ..core.kinds import Timing, values
from ..core.scenario import builtin_scenario, BUILTIN_SCENARIOS, load_scenario

__all__ = ['read_only', 'declare_scenario', 'enum_parameter', 'declare_timing',
           'declare_command_delay', 'declare_fleet']


def read_only(description: str) -> ParameterDescriptor:
    """Descriptor of a parameter read once at start-up.

    ``ros2 param set`` is refused (it would report success and change nothing).
    """
    return ParameterDescriptor(description=description, read_only=True)


def declare_scenario(node, default: str = 'double_integrator',
                     description: str = 'scenario YAML path, or a built-in model name'):
    """Declare the scenario parameters on ``node`` and return the Scenario they name.

    The parameters are read only: the graph is built from them at start-up. Returns None
    if ``scenario`` is ''.
    """
    scenario = node.declare_parameter(
        'scenario', default,
        read_only(description=f'{description} {sorted(BUILTIN_SCENARIOS)}')).value
    agents = node.declare_parameter(
        'agents', 5, read_only(description='agents of a built-in scenario')).value
    targets = node.declare_parameter(
        'targets', 0, read_only(description='targets of a built-in scenario '
                                            '(0: as many as agents)')).value
    seed = node.declare_parameter(
        'seed', 0, read_only(description='seed of a built-in scenario')).value
    if not scenario:
        return None
    if scenario in BUILTIN_SCENARIOS:
        return builtin_scenario(scenario, agents, targets or None, seed)
    return _load_cached(scenario)


def enum_parameter(name: str, value: str, kind):
    """Parameter ``name``'s ``value`` as a member of the StrEnum ``kind``.

    ValueError naming the parameter, the choices and the value otherwise.
    """
    if value not in values(kind):
        raise ValueError(f'parameter {name} must be one of {values(kind)}, got {value!r}')
    return kind(value)


def declare_timing(node) -> Timing:
    """Declare and validate the ``timing`` parameter (read only): lockstep or live."""
    timing = node.declare_parameter(
        'timing', Timing.LOCKSTEP.value,
        read_only(description=f'{values(Timing)}: lockstep = step by step with sim_node '
                              '(deterministic); live = on timers, against any world')).value
    return enum_parameter('timing', timing, Timing)


def declare_command_delay(node, period: float) -> float:
    """Declare ``command_delay`` (read only, s); < 0 (the default) means one ``period``.

    The time from a controller's tick to the world holding its command: the controllers
    compensate it (:class:`core.live.LiveController`), and the assignment node carries
    each agent's state under the commands it heard, each held from its stamp + this delay.
    Give both nodes the same value.
    """
    command_delay = node.declare_parameter(
        'command_delay', -1.0,
        read_only(description='s: expected time from a tick to the world holding its '
                              'command, compensated (core.live.LiveController); '
                              '< 0: one control period')).value
    if not math.isfinite(command_delay):
        raise ValueError(f'parameter command_delay must be finite, got {command_delay}')
    return period if command_delay < 0 else float(command_delay)


def declare_fleet(node):
    """Declare ``fleet`` and the scenario parameters; return the Fleet to task.

    The fleet file's, else the one the scenario implies (:func:`core.fleet.fleet_of`).
    """
    from ..core.fleet import fleet_of, load_fleet
    path = node.declare_parameter(
        'fleet', '', read_only(description='fleet YAML path (live timing); empty: the '
                                           'fleet the scenario implies')).value
    scenario = declare_scenario(node)
    if path:
        fleet = load_fleet(path)
        unwired = fleet.not_yet_wired()
        if unwired:
            raise ValueError(f'fleet {path}: the nodes do not run {", ".join(unwired)} yet '
                             '(docs/VEHICLES.md)')
        return fleet
    if scenario is None:
        raise ValueError('parameters fleet and scenario are both empty: name one')
    return fleet_of(scenario)


@functools.lru_cache(maxsize=4)
def _load_cached(path: str):
    # Many controller nodes share one process and one scenario file.
    return load_scenario(path)
