# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The :class:`Scenario`: who is in the world, how they start, and how the run is set up.

A :class:`Scenario` is a plain object, checked whole when it is built (each refusal a
:class:`~.scenario_limits.ScenarioError` naming the field and the value), that round-trips
through YAML (:meth:`Scenario.to_yaml` / :meth:`Scenario.from_yaml`, read as hostile by
:mod:`.scenario_yaml`) and through NumPy ``.npz`` (:meth:`Scenario.to_npz` /
:meth:`Scenario.from_npz`, :mod:`.scenario_npz`: the same fields as arrays, for swarms beyond
what a 2 MiB YAML holds); the reference simulator and the node graph read the same files.
Entities are named ``agent_<i>`` and ``target_<j>`` (also their ROS namespaces).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import json
import math
from pathlib import Path
from typing import ClassVar

import numpy as np
import yaml

from .fleet import fleet_of
from .lqt import check_goals, ContinuousLQT, TrackingError
from .models import LinearModel, model_from_dict, model_to_dict, ModelError
from .roster import agent_name, Roster, target_name
from .safety import barrier_model_problem
from .scenario_limits import MAX_ENTITIES, MAX_PLAN_ENTITIES, ScenarioError
from .scenario_npz import read_npz, write_npz
from .scenario_yaml import read_yaml_file
from .separation import closest_pair

__all__ = ['Scenario', 'PlanningScenario', 'Event', 'EVENT_TYPES', 'own_states',
           'stack_padded']

EVENT_TYPES = ('agent_removed', 'target_appears')

#: Output-tracking pairs checked so far (both models' specs as JSON → refusal or None):
#: a scenario is validated wherever it is built, a design costs ~0.1 s.
_PAIR_REFUSALS: dict = {}


@dataclass(frozen=True)
class Event:
    """A scheduled change of the active sets.

    ``agent_removed``: agent ``index`` leaves at ``time``. ``target_appears``:
    target ``index`` enters at ``time`` with its scenario state (which is its
    state at that time); it does not exist before.
    """

    time: float
    type: str
    index: int

    def to_dict(self):
        key = 'agent' if self.type == 'agent_removed' else 'target'
        return {'time': self.time, 'type': self.type, key: self.index}


def _number(field_name: str, value, *, positive=False, nonnegative=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f'{field_name} must be a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise ScenarioError(f'{field_name} must be finite, got {value}')
    if positive and value <= 0:
        raise ScenarioError(f'{field_name} must be > 0, got {value}')
    if nonnegative and value < 0:
        raise ScenarioError(f'{field_name} must be ≥ 0, got {value}')
    return value


@dataclass
class Scenario(Roster):
    """A seeded engagement of n agents and m targets.

    A fleet plus initial states plus scheduled events: the fleet interface
    (:class:`~.roster.Roster`: models, names, periods) with the states the world starts
    from, the goals, the events and the run's length. :attr:`fleet` is the
    :class:`~.fleet.Fleet` it implies (the simulator's topics).

    Attributes
    ----------
    name : str
    models : dict of str → LinearModel
        Every model any entity uses, by name.
    agent_models : list of str (n,)
    target_models : list of str (m,)
    agent_states : array (n, d)
    target_states : array (m, d)
        Initial states (m, m/s, rad, rad/s per the model's state names). In a mixed
        swarm d is the side's largest state dimension and each row is its model's
        state followed by zeros (:func:`own_states` cuts it back); YAML holds each
        row at its model's length.
    target_goals : array (m, d)
        Terminal rest state each target regulates to (rows as ``target_states``).
    duration : float
        Run length (s of sim time).
    control_period : float
        Controller period h (s); the graph steps at this period.
    capture_radius : float
        ε (m): an agent within ε of its target's position captures it; 0 disables.
    replan_period : float
        Re-solve period (s) of the distance-based (EMD) baseline.
    emd_exponent : float
        α of the EMD cost ‖p − q‖^α (1 or 2).
    seed : int or None
        Seed the states were drawn with (informational).
    events : list of Event
    safety_radius : float
        r (m): no two agents should come closer (0, the default: off). Separation
        violations are counted against it, and the safety filter
        (:mod:`dot_assign_ros.core.safety`) keeps it. A scenario whose agents start closer
        than r, or whose targets' goals are closer than r (agents sitting on them would
        be), is refused, naming the pair and the distance; so is r > 0 with an agent
        model the filter cannot keep apart (relative degree ≠ 2, e.g. the quadcopter).
    """

    name: str
    models: dict
    agent_models: list
    target_models: list
    agent_states: np.ndarray
    target_states: np.ndarray
    target_goals: np.ndarray
    duration: float = 5.0
    control_period: float = 0.02
    capture_radius: float = 0.0
    replan_period: float = 0.1
    emd_exponent: float = 1.0
    seed: int | None = None
    events: list = field(default_factory=list)
    safety_radius: float = 0.0

    #: Most agents + targets :meth:`validate` accepts (the graph's limit).
    entity_limit: ClassVar[int] = MAX_ENTITIES

    def __post_init__(self):
        self.validate()

    # ------------------------------------------------------------------ checks
    def validate(self):
        """Raise :class:`ScenarioError` naming the first bad field and value."""
        if not isinstance(self.name, str) or not self.name:
            raise ScenarioError(f'name must be a non-empty string, got {_short(self.name)}')
        if not isinstance(self.models, dict) or not self.models:
            raise ScenarioError('models must map model names to models')
        for key, model in self.models.items():
            if not isinstance(model, LinearModel):
                raise ScenarioError(f'models.{key} must be a LinearModel, got {type(model)}')
        for field_name in ('agent_models', 'target_models'):
            names = getattr(self, field_name)
            if not isinstance(names, (list, tuple)):
                raise ScenarioError(f'{field_name} must be a list of model names, got '
                                    f'{_short(names)}')
            for i, model_name in enumerate(names):
                if not isinstance(model_name, str):
                    raise ScenarioError(f'{field_name}[{i}] must be a model name (a string), '
                                        f'got {_short(model_name)}')
        n, m = len(self.agent_models), len(self.target_models)
        if n < 1:
            raise ScenarioError('agent_models must list at least one agent, got 0')
        if m < 1:
            raise ScenarioError('target_models must list at least one target, got 0')
        if n + m > self.entity_limit:
            raise ScenarioError(f'{n} agents + {m} targets exceed the limit of '
                                f'{self.entity_limit} entities')
        for field_name, names in (('agent_models', self.agent_models),
                                  ('target_models', self.target_models)):
            for i, model_name in enumerate(names):
                if model_name not in self.models:
                    raise ScenarioError(f'{field_name}[{i}] = {model_name!r} is not in models '
                                        f'{sorted(self.models)}')
        widths = {'agent': self._width(self.agent_models),
                  'target': self._width(self.target_models)}
        for field_name, names in (('agent_states', self.agent_models),
                                  ('target_states', self.target_models),
                                  ('target_goals', self.target_models)):
            width = widths[field_name.split('_')[0]]
            array = np.asarray(getattr(self, field_name), dtype=float)
            if array.shape != (len(names), width):
                raise ScenarioError(f'{field_name} must have shape ({len(names)}, {width}), got '
                                    f'{array.shape}')
            bad = ~np.isfinite(array)
            if bad.any():
                i, k = np.argwhere(bad)[0]
                raise ScenarioError(f'{field_name}[{i}][{k}] is {array[i, k]}: states must be '
                                    'finite')
            for i, model_name in enumerate(names):
                d = self.models[model_name].state_dim
                if d < width and np.any(array[i, d:]):
                    k = d + int(np.flatnonzero(array[i, d:])[0])
                    raise ScenarioError(
                        f'{field_name}[{i}][{k}] is {array[i, k]}: model {model_name!r} has '
                        f'{d} states; a mixed swarm pads shorter rows with zeros')
            setattr(self, field_name, array)
        self._check_pairs()
        for j, model_name in enumerate(self.target_models):
            try:
                check_goals(self.models[model_name],
                            self.target_goals[j:j + 1, :self.models[model_name].state_dim],
                            f'target_goals[{j}]')
            except ModelError as err:
                raise ScenarioError(str(err)) from None
        self.duration = _number('duration', self.duration, positive=True)
        self.control_period = _number('control_period', self.control_period, positive=True)
        self.capture_radius = _number('capture_radius', self.capture_radius, nonnegative=True)
        self.safety_radius = _number('safety_radius', self.safety_radius, nonnegative=True)
        if self.safety_radius > 0:
            self._check_separable()
        self.replan_period = _number('replan_period', self.replan_period, positive=True)
        if self.seed is not None and (isinstance(self.seed, bool)
                                      or not isinstance(self.seed, (int, np.integer))
                                      or self.seed < 0):
            raise ScenarioError(f'seed must be a whole number ≥ 0 or null, got '
                                f'{_short(self.seed)}')
        if self.seed is not None:
            self.seed = int(self.seed)
        if isinstance(self.emd_exponent, bool) or self.emd_exponent not in (1, 2):
            raise ScenarioError(f'emd_exponent must be 1 or 2, got {self.emd_exponent!r}')
        self._check_multiple('duration', self.duration)
        self._check_multiple('replan_period', self.replan_period)
        if not isinstance(self.events, (list, tuple)):
            raise ScenarioError(f'events must be a list of mappings, got {_short(self.events)}')
        events = []
        for i, event in enumerate(self.events):
            events.append(self._event(i, event, n, m))
        self.events = sorted(events, key=lambda e: e.time)

    def _check_separable(self):
        """Refuse a safety radius no run could keep: models, starts, goals (see the class)."""
        for name in dict.fromkeys(self.agent_models):
            problem = barrier_model_problem(self.models[name])
            if problem:
                raise ScenarioError(f'safety_radius = {self.safety_radius} m: {problem}')
        for field_name, states, names, label in (
                ('agent_states', self.agent_states, self.agent_models, agent_name),
                ('target_goals', self.target_goals, self.target_models, target_name)):
            positions = np.array([self.models[name].positions(row)
                                  for row, name in zip(states, names)])
            distance, a, b = closest_pair(positions)
            if distance < self.safety_radius:
                raise ScenarioError(
                    f'{field_name}: {label(a)} and {label(b)} are {distance:.6g} m apart, '
                    f'closer than safety_radius = {self.safety_radius} m')

    def _width(self, names) -> int:
        """Columns of one side's state arrays: the largest state dimension among ``names``."""
        return max(self.models[name].state_dim for name in names)

    def _check_pairs(self):
        """Refuse an agent model that cannot track a target model (output tracking).

        Pairs of models with the same states are state tracking, priced as before; the
        others need one continuous design each to know (TrackingError names the pair).
        """
        for a_name in dict.fromkeys(self.agent_models):
            for t_name in dict.fromkeys(self.target_models):
                a, t = self.models[a_name], self.models[t_name]
                if a.state_names == t.state_names:
                    continue
                key = json.dumps([model_to_dict(a), model_to_dict(t)], sort_keys=True)
                if key not in _PAIR_REFUSALS:
                    try:
                        ContinuousLQT(a, t)
                        _PAIR_REFUSALS[key] = None
                    except TrackingError as err:
                        _PAIR_REFUSALS[key] = str(err)
                if _PAIR_REFUSALS[key]:
                    raise ScenarioError(f'agent_models / target_models: {_PAIR_REFUSALS[key]}')

    def _check_multiple(self, field_name: str, value: float):
        steps = value / self.control_period
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
            raise ScenarioError(f'{field_name} = {value} s must be a whole number of '
                                f'control_period = {self.control_period} s')

    def _event(self, i: int, event, n: int, m: int) -> Event:
        if isinstance(event, Event):
            event = event.to_dict()
        if not isinstance(event, dict):
            raise ScenarioError(f'events[{i}] must be a mapping, got {event!r}')
        kind = event.get('type')
        if kind not in EVENT_TYPES:
            raise ScenarioError(f'events[{i}].type must be one of {EVENT_TYPES}, got {kind!r}')
        key, limit = ('agent', n) if kind == 'agent_removed' else ('target', m)
        index = event.get(key)
        if isinstance(index, bool) or not isinstance(index, int) or not 0 <= index < limit:
            raise ScenarioError(f'events[{i}].{key} must be an index in [0, {limit}), got '
                                f'{index!r}')
        time = _number(f'events[{i}].time', event.get('time'), positive=True)
        if time >= self.duration:
            raise ScenarioError(f'events[{i}].time = {time} must be before duration = '
                                f'{self.duration}')
        self._check_multiple(f'events[{i}].time', time)
        unknown = set(event) - {'time', 'type', key}
        if unknown:
            raise ScenarioError(f'events[{i}] has unknown fields {sorted(map(str, unknown))}')
        return Event(time=time, type=kind, index=index)

    # ------------------------------------------------------------- properties
    @property
    def num_steps(self) -> int:
        return int(round(self.duration / self.control_period))

    @property
    def fleet(self):
        """The :class:`~.fleet.Fleet` this scenario implies (:func:`~.fleet.fleet_of`)."""
        return fleet_of(self)

    def initially_active_targets(self) -> np.ndarray:
        """Mask (m,) of targets present at t = 0 (not waiting for an appear event)."""
        active = np.ones(self.num_targets, dtype=bool)
        for event in self.events:
            if event.type == 'target_appears':
                active[event.index] = False
        return active

    # ----------------------------------------------------------------- YAML
    def to_dict(self) -> dict:
        return {
            'name': self.name,
            'models': {k: model_to_dict(v) for k, v in self.models.items()},
            'agent_models': list(self.agent_models),
            'target_models': list(self.target_models),
            'agent_states': self._rows_out(self.agent_states, self.agent_models),
            'target_states': self._rows_out(self.target_states, self.target_models),
            'target_goals': self._rows_out(self.target_goals, self.target_models),
            'duration': self.duration,
            'control_period': self.control_period,
            'capture_radius': self.capture_radius,
            'replan_period': self.replan_period,
            'emd_exponent': self.emd_exponent,
            'seed': self.seed,
            'events': [e.to_dict() for e in self.events],
            'safety_radius': self.safety_radius,
        }

    def _rows_out(self, array: np.ndarray, names) -> list:
        """State rows as lists, each at its model's length (as YAML holds them)."""
        return [row[:self.models[name].state_dim].tolist() for row, name in zip(array, names)]

    @classmethod
    def from_dict(cls, data) -> 'Scenario':
        if not isinstance(data, dict):
            raise ScenarioError(f'a scenario must be a mapping, got {type(data).__name__}')
        known = {'name', 'models', 'agent_models', 'target_models', 'agent_states',
                 'target_states', 'target_goals', 'duration', 'control_period',
                 'capture_radius', 'replan_period', 'emd_exponent', 'seed', 'events',
                 'safety_radius'}
        unknown = set(data) - known
        if unknown:
            raise ScenarioError(f'unknown scenario fields {sorted(unknown)}')
        required = {'name', 'models', 'agent_models', 'target_models', 'agent_states',
                    'target_states', 'target_goals'}
        missing = required - set(data)
        if missing:
            raise ScenarioError(f'scenario is missing fields {sorted(missing)}')
        models = data['models']
        if not isinstance(models, dict):
            raise ScenarioError(f'models must be a mapping, got {_short(models)}')
        for key in models:
            if not isinstance(key, str):
                raise ScenarioError(f'models: model names must be strings, got {key!r}')
        try:
            built = {key: model_from_dict(key, spec) for key, spec in models.items()}
        except ModelError as err:
            raise ScenarioError(f'models: {err}') from None
        fields = dict(data)
        fields['models'] = built
        for key, names_key in (('agent_states', 'agent_models'),
                               ('target_states', 'target_models'),
                               ('target_goals', 'target_models')):
            rows = _padded_rows(key, data[key], data[names_key], built)
            try:
                fields[key] = np.array(rows, dtype=float)
            except (TypeError, ValueError):
                raise ScenarioError(f'{key} must be a list of equal-length number lists'
                                    f'{_first_bad_row(rows)}') from None
        fields.setdefault('events', [])
        return cls(**fields)

    def to_yaml(self, path) -> Path:
        path = Path(path)
        path.write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))
        return path

    @classmethod
    def from_yaml(cls, path) -> 'Scenario':
        """Read a scenario file: at most MAX_FILE_BYTES, parsed safely (:mod:`.scenario_yaml`)."""
        return cls.from_dict(read_yaml_file(path, 'scenario file'))

    # ------------------------------------------------------------------ .npz
    def to_npz(self, path) -> Path:
        """Write the scenario as a NumPy ``.npz`` (layout: :mod:`.scenario_npz`)."""
        return write_npz(self, path)

    @classmethod
    def from_npz(cls, path) -> 'Scenario':
        """Read a ``.npz`` scenario (never a pickle; size rule: :mod:`.scenario_npz`)."""
        return cls.from_dict(read_npz(path, cls.entity_limit))


class PlanningScenario(Scenario):
    """A scenario that is only planned (``dot-assign plan``), of up to MAX_PLAN_ENTITIES.

    The same fields and checks as :class:`Scenario`, whose MAX_ENTITIES bounds what the node
    graph runs.
    """

    entity_limit: ClassVar[int] = MAX_PLAN_ENTITIES


def _short(value, limit: int = 80) -> str:
    """``repr(value)``, cut to ``limit`` characters (for messages about hostile input)."""
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + '...'


def _first_bad_row(rows) -> str:
    """Where a list of state rows stops being rectangular and numeric (for messages)."""
    if not isinstance(rows, (list, tuple)):
        return f', got {rows!r}'
    width = None
    for i, row in enumerate(rows):
        if not isinstance(row, (list, tuple)):
            return f': row [{i}] is {row!r}'
        for k, value in enumerate(row):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f': [{i}][{k}] is {value!r}'
        if width is None:
            width = len(row)
        elif len(row) != width:
            return f': row [{i}] has {len(row)} values, row [0] has {width}'
    return ''


def own_states(model: LinearModel, states: np.ndarray) -> np.ndarray:
    """The model's own states (..., d_model) of rows (..., d) padded for a mixed swarm."""
    return states[..., :model.state_dim]


def stack_padded(rows, width: int | None = None) -> np.ndarray:
    """State rows of different lengths as one (k, width) array, zero-padded on the right.

    ``width`` defaults to the longest row; rows of one length stack as ``np.array`` would.
    """
    rows = [np.asarray(row, dtype=float) for row in rows]
    width = max((len(row) for row in rows), default=0) if width is None else width
    out = np.zeros((len(rows), width))
    for k, row in enumerate(rows):
        out[k, :len(row)] = row
    return out


def _padded_rows(field_name: str, rows, names, models: dict):
    """YAML state rows of a mixed swarm (each at its model's length) padded with zeros.

    Rows of a side whose models share a state dimension are returned as they are (the
    validator checks their shape); otherwise each row must have its own model's length
    (or the full padded width).
    """
    if not isinstance(rows, (list, tuple)) or not isinstance(names, (list, tuple)):
        return rows
    dims = {models[name].state_dim for name in names if isinstance(name, str) and name in models}
    if len(dims) < 2 or len(rows) != len(names):
        return rows
    width = max(dims)
    out = []
    for i, (row, name) in enumerate(zip(rows, names)):
        model = models.get(name) if isinstance(name, str) else None
        if not isinstance(row, (list, tuple)) or model is None:
            return rows                      # the validator names what is wrong
        if len(row) not in (model.state_dim, width):
            raise ScenarioError(f'{field_name}[{i}] has {len(row)} values; model {name!r} '
                                f'has {model.state_dim} states')
        out.append(list(row) + [0.0] * (width - len(row)))
    return out
