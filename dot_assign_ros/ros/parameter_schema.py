# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Every node's parameters, written once: name, type, default, range or choices, units.

A node's schema is a tuple of :class:`Parameter` entries. From it
:func:`ros.parameters.declare` makes the rclpy declarations (descriptors with the
description, ``read_only`` and the choices or range as ``additional_constraints``) and
checks every value; :func:`ros.parameters.on_set_parameters` validates the run-time
ones; the runner and the CLI take their choices from it, and :func:`markdown` writes
``docs/PARAMETERS.md``::

    python -m dot_assign_ros.ros.parameter_schema > docs/PARAMETERS.md

Entries every node that takes them shares (``SCENARIO``, ``TIMING``, ``WORLD_FRAME`` …)
are written once here. This module imports no rclpy.
"""

from __future__ import annotations

import dataclasses
import math

from ..core.kinds import CommandTiming, PlanBackend, Policy, Timing, values
from ..core.safety import DEFAULT_GAINS
from ..core.scenario_builtins import BUILTIN_SCENARIOS

__all__ = ['ParameterError', 'Range', 'Parameter', 'FINITE', 'POSITIVE', 'FINITE_POSITIVE',
           'FINITE_NON_NEGATIVE', 'SCENARIO', 'AGENTS', 'TARGETS', 'SEED', 'TIMING',
           'WORLD_FRAME', 'FLEET', 'COMMAND_DELAY', 'EXIT_WITH_SIM', 'SIM', 'ASSIGNMENT',
           'CONTROLLER', 'MARKERS', 'RECORDER', 'NODES', 'entry', 'check', 'declared',
           'markdown']


class ParameterError(ValueError):
    """A parameter value outside its choices or range; the message names both."""


@dataclasses.dataclass(frozen=True)
class Range:
    """Numbers above ``low`` (or at it, ``inclusive``); ``finite`` also refuses ±inf."""

    low: float | None = None
    inclusive: bool = False
    finite: bool = True

    @property
    def text(self) -> str:
        """The range as the docs and the error messages write it: ``finite and > 0``."""
        bound = '' if self.low is None else f'{">=" if self.inclusive else ">"} {self.low:g}'
        return ' and '.join(part for part in ('finite' if self.finite else '', bound) if part)

    def holds(self, value: float) -> bool:
        if math.isnan(value) or (self.finite and math.isinf(value)):
            return False
        if self.low is None:
            return True
        return value >= self.low if self.inclusive else value > self.low


FINITE = Range()
FINITE_POSITIVE = Range(0.0)
FINITE_NON_NEGATIVE = Range(0.0, inclusive=True)
POSITIVE = Range(0.0, finite=False)              # inf allowed: "never"


@dataclasses.dataclass(frozen=True)
class Parameter:
    """One parameter of a node.

    Parameters
    ----------
    name : str
    default : bool, int, float, str or list of str
        Also the parameter's type (rclpy types a parameter by its default).
    description : str
        What it is, with its unit.
    choices : tuple of str
        The values allowed, if a few.
    range : Range, optional
        The numbers allowed.
    run_time : bool
        May change during a run (``ros2 param set``); all others are read-only.
    timing : str, optional
        Declared only under this ``timing`` (``live``): a parameter of that timing alone.
    """

    name: str
    default: object
    description: str
    choices: tuple = ()
    range: Range | None = None
    run_time: bool = False
    timing: str | None = None

    @property
    def type_name(self) -> str:
        """``bool``, ``int``, ``float``, ``str`` or ``str[]``."""
        if isinstance(self.default, list):
            return 'str[]'
        return type(self.default).__name__

    @property
    def constraints(self) -> str:
        """The choices or the range, in words ('' if none)."""
        if self.choices:
            return f'one of {self.choices}'
        return self.range.text if self.range is not None else ''

    def problem(self, value) -> str | None:
        """Why ``value`` is not allowed, naming the parameter and the value; or None."""
        if self.choices and value not in self.choices:
            return f'parameter {self.name} must be one of {self.choices}, got {value!r}'
        if self.range is not None:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f'parameter {self.name} must be a number, got {value!r}'
            if not self.range.holds(value):
                return f'parameter {self.name} must be {self.range.text}, got {value}'
        return None

    def check(self, value):
        """``value`` if allowed; ParameterError (a ValueError) naming both otherwise."""
        problem = self.problem(value)
        if problem:
            raise ParameterError(problem)
        return value

    def but(self, **changes) -> Parameter:
        """This entry with some fields changed (another node's default, say)."""
        return dataclasses.replace(self, **changes)


# ------------------------------------------------------------- shared by several nodes
SCENARIO = Parameter('scenario', 'double_integrator',
                     f'scenario YAML path, or a built-in model name {sorted(BUILTIN_SCENARIOS)}')
AGENTS = Parameter('agents', 5, 'agents of a built-in scenario')
TARGETS = Parameter('targets', 0, 'targets of a built-in scenario (0: as many as agents)')
SEED = Parameter('seed', 0, 'seed of a built-in scenario')
TIMING = Parameter('timing', Timing.LOCKSTEP.value,
                   'lockstep = step by step with sim_node, each step waiting for every '
                   "command (deterministic); live = on the node's clock and timers, "
                   'against any world', choices=values(Timing))
WORLD_FRAME = Parameter('world_frame', 'map', 'REP-105 world-fixed frame of all states')
FLEET = Parameter('fleet', '', 'fleet YAML path; empty: the fleet the scenario implies',
                  timing=Timing.LIVE)
COMMAND_DELAY = Parameter('command_delay', -1.0,
                          's: expected time from a tick to the world holding its command, '
                          'compensated (core.live.LiveController); < 0: one control period',
                          range=FINITE, timing=Timing.LIVE)
EXIT_WITH_SIM = Parameter('exit_when_done', True,
                          "exit once the sim's sim/summary says the run has ended")

_SCENARIO = (SCENARIO, AGENTS, TARGETS, SEED)

# ------------------------------------------------------------------------- the nodes
SIM = (
    TIMING, *_SCENARIO,
    Parameter('real_time', False, 'pace steps to the wall clock'),
    Parameter('real_time_factor', 1.0, 'sim seconds per wall second in real-time mode',
              range=FINITE_POSITIVE, run_time=True),
    Parameter('command_timeout', 5.0, "wall s to wait for a step's commands before "
              'marking agents lost', range=FINITE_POSITIVE, run_time=True),
    Parameter('startup_timeout', 120.0, "wall s to wait for the first step's commands "
              '(graph start-up)', range=FINITE_POSITIVE),
    WORLD_FRAME,
    Parameter('exit_when_done', True, 'stop spinning once the summary is delivered'),
    Parameter('wait_for', [''], 'names that must report on sim/ready before the first step '
              '(a recorder, the runner); bounded by startup_timeout'),
    Parameter('state_rate', 0.0, 'states published per s (Hz; 0: the control rate)',
              range=FINITE_NON_NEGATIVE, timing=Timing.LIVE),
    Parameter('substeps', 4, 'fine steps per control period the world is integrated at '
              '(commands act at them)', timing=Timing.LIVE),
    Parameter('command_latency', 0.0, 'injected delay (s) from a command arriving '
              '(command_timing stamp: from its stamp) to its effect', timing=Timing.LIVE),
    Parameter('command_timing', CommandTiming.ARRIVAL.value,
              'a command is held from its arrival (arrival) or from its stamp (stamp, a '
              'timed command; from when it comes if the world has stepped past that) + '
              'command_latency', choices=values(CommandTiming), timing=Timing.LIVE),
    Parameter('command_drop', 0.0, 'probability that a command is lost', timing=Timing.LIVE),
    Parameter('state_jitter', 0.0, 'each state sample time is off its grid by up to this '
              '(s, < half the state period)', timing=Timing.LIVE),
    Parameter('state_drop', 0.0, 'probability that a published state sample is lost',
              timing=Timing.LIVE),
    Parameter('drop_seed', 0, 'seed of the jitter and drops', timing=Timing.LIVE),
    Parameter('world_lag', 0.0, 's the world is stepped behind its clock (its states go '
              'out that much later): a timed command this sim takes up to that late (its '
              'executor busy) still acts at its stamp + command_latency',
              range=FINITE_NON_NEGATIVE, timing=Timing.LIVE),
)

ASSIGNMENT = (
    TIMING, FLEET, *_SCENARIO,
    Parameter('policy', Policy.DYN.value, 'assignment policy: dyn = exact LQT cost, planned '
              'once; emd = distance, re-planned every replan_period', choices=values(Policy)),
    Parameter('backend', PlanBackend.AUTO.value, 'assignment solver: auto = the certified '
              'sparse solver for large swarms, else pot', choices=values(PlanBackend)),
    Parameter('recovery_timeout', 2.0, 'wall s a late-started instance waits for the plan '
              'in force before planning anew'),
    WORLD_FRAME,
    Parameter('agent_timeout', 1.0, 's (node clock): an agent (or target) silent this long '
              'is lost and the others re-planned', range=FINITE_POSITIVE, timing=Timing.LIVE),
    Parameter('plan_deadline', 10.0, 's (node clock): the first plan waits this long for '
              'every member, then plans over those heard', range=FINITE_POSITIVE,
              timing=Timing.LIVE),
    COMMAND_DELAY,
    EXIT_WITH_SIM,
)

CONTROLLER = (
    TIMING, FLEET, *_SCENARIO, WORLD_FRAME,
    Parameter('state_timeout', 0.5, 's (node clock): an own or target state older than '
              'this gives the safe command', range=FINITE_POSITIVE, timing=Timing.LIVE),
    COMMAND_DELAY,
    Parameter('safety_filter', True, 'keep the scenario or fleet safety_radius (> 0) with the '
              'safety filter; false: fly the LQT commands unfiltered (separation is still '
              'measured)'),
    Parameter('barrier_alpha1', DEFAULT_GAINS[0], 'safety filter barrier gain alpha1 (1/s); '
              'the filter acts when the scenario or fleet has safety_radius > 0',
              range=FINITE_POSITIVE),
    Parameter('barrier_alpha2', DEFAULT_GAINS[1], 'safety filter barrier gain alpha2 (1/s)',
              range=FINITE_POSITIVE),
    Parameter('sensing_radius', 0.0, 'm: other agents closer than this always constrain '
              "an agent's safety filter (0: max(1 m, 3 safety_radius)); farther ones where "
              'their speeds need it', range=FINITE_NON_NEGATIVE),
    EXIT_WITH_SIM,
)

MARKERS = (
    *_SCENARIO, WORLD_FRAME,
    Parameter('marker_rate', 5.0, 'MarkerArrays published per second (Hz)',
              range=FINITE_POSITIVE),
    Parameter('stale_after', 2.0, 'wall s after which a silent entity is taken off the view',
              range=FINITE_POSITIVE),
    Parameter('marker_scale', 0.5, 'marker size (m)', range=FINITE_POSITIVE),
    EXIT_WITH_SIM,
)

RECORDER = (
    Parameter('discovery_period', 0.5, 'wall s between looks for new topics',
              range=POSITIVE),
    Parameter('checkpoint_period', 0.5, 'wall s between checkpoints: a killed recorder loses '
              'at most this much', range=POSITIVE),
    Parameter('drain_quiet', 0.2, 'on SIGINT, wall s without a new message before closing '
              'the bag', range=POSITIVE),
    Parameter('drain_timeout', 5.0, 'on SIGINT, most wall s spent draining', range=POSITIVE),
    Parameter('max_stamp_skew', 3600.0, "s: a stamp further than this from the recorder's "
              'clock is on another clock (wall-stamped diagnostics) and is not used as the '
              'bag timestamp', range=POSITIVE),
    Parameter('ready_timeout', 60.0, 'wall s to wait for a publisher on every topic of the '
              'scenario before reporting ready anyway', range=POSITIVE),
    Parameter('ready_settle', 0.3, 'wall s between every expected topic matching here and '
              'reporting ready, for the publishers to match this node too', range=POSITIVE),
    Parameter('ready_name', 'recorder', 'name reported on /sim/ready once subscribed '
              "(the sim's wait_for lists it)"),
    SCENARIO.but(default='', description='scenario YAML of the graph (subscribe to its topics '
                 'before they are published; empty: discovery only), or a built-in model '
                 f'name {sorted(BUILTIN_SCENARIOS)}'),
    AGENTS, TARGETS, SEED,
)

#: Node name → (executable, schema), in the order docs/PARAMETERS.md lists them.
NODES = {
    'sim': ('sim_node', SIM),
    'assignment': ('assignment_node', ASSIGNMENT),
    'controller': ('controller_node, controllers', CONTROLLER),
    'markers': ('markers_node', MARKERS),
    'recorder': ('recorder', RECORDER),
}


def entry(schema, name: str) -> Parameter:
    """The entry of ``name`` in ``schema``; KeyError if it has none."""
    for parameter in schema:
        if parameter.name == name:
            return parameter
    raise KeyError(name)


def check(schema, name: str, value):
    """``value`` if ``schema``'s ``name`` allows it; ParameterError naming both otherwise."""
    return entry(schema, name).check(value)


def declared(schema, timing: str | None = None) -> tuple:
    """The entries a node of ``timing`` declares, in declaration order."""
    return tuple(p for p in schema if p.timing is None or p.timing == timing)


def _cell(value) -> str:
    """A default as YAML writes it, in code quotes."""
    text = str(value).lower() if isinstance(value, bool) else repr(value)
    return f'`{text}`'


def markdown() -> str:
    """``docs/PARAMETERS.md``: one table per node, from the schemas above."""
    lines = ['# Parameters', '',
             'Generated from `dot_assign_ros/ros/parameter_schema.py`; do not edit. After a',
             'change to the schema: `python -m dot_assign_ros.ros.parameter_schema > '
             'docs/PARAMETERS.md`',
             '(`tests/unit/test_parameter_schema.py` checks this file equals it).', '',
             'Every parameter is read-only (read once at start-up; `ros2 param set` is '
             'refused) unless', 'marked run-time. A value outside its choices or range stops '
             'the node with exit code 2 and', 'a message naming the parameter and the value; '
             'a refused run-time change keeps the old value.',
             'Rows marked *live* are declared only with `timing:=live`.', '']
    for node, (executable, schema) in NODES.items():
        lines += [f'## {node}', '', f'Executable: `{executable}`.', '',
                  '| name | type | default | choices / range | set | description |',
                  '|---|---|---|---|---|---|']
        for p in schema:
            when = '*live*: ' if p.timing == Timing.LIVE else ''
            lines.append(f'| `{p.name}` | {p.type_name} | {_cell(p.default)} | '
                         f'{p.constraints.replace("|", "/")} | '
                         f'{"run-time" if p.run_time else "read-only"} | '
                         f'{when}{p.description} |')
        lines.append('')
    return '\n'.join(lines)


if __name__ == '__main__':
    print(markdown(), end='')
