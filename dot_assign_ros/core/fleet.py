# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A fleet: who the tasking nodes task in ``live`` timing, and where each one's topics are.

A fleet names each agent and target (any ROS name token: ``cf3``, ``uav_12``), its model
(a built-in or a user LTI model, as scenarios allow), its state topic and message type
(``nav_msgs/msg/Odometry``, or ``sensor_msgs/msg/JointState`` for states Odometry cannot
hold), each agent's command topic, and each target's goal (in the file, or on a latched
topic). No initial states: the world publishes those. A fleet file::

    name: lab_swarm
    control_period: 0.02          # s; default: the models' recommended period
    models:                       # optional: user models, as in a scenario
      heavy_di: {base: double_integrator, R: [[4, 0, 0], [0, 4, 0], [0, 0, 4]]}
    agents:
      - {name: cf1, model: double_integrator}          # cf1/odom in, cf1/cmd out
      - {name: cf2, model: heavy_di, state_topic: mocap/cf2, command_topic: cf2/accel}
    targets:
      - {name: t1, model: double_integrator, goal: [5, 0, 1, 0, 0, 0]}
      - {name: t2, model: double_integrator}             # goal latched on t2/goal
    safety_radius: 0.3            # m; optional, default 0 (off): agents kept this far apart

A ``safety_radius`` > 0 is refused for agent models the safety filter cannot keep apart
(:func:`~.safety.barrier_model_problem`: the quadcopter) and when two goals given in the
file are closer than it (naming both targets and the distance).

Topic names are relative (resolved in the node's graph namespace, so namespaces and
``--ros-args -r`` remapping work as usual) or absolute; every topic a fleet names is its
own (two fields naming one topic are refused, naming both). A scenario implies its fleet
(:func:`fleet_of`): the sim's topics, names ``agent_<i>``, ``target_<j>``, its goals.

Real vehicles (docs/VEHICLES.md): per agent ``command_type`` (:mod:`.command_types`) and
``min_command_rate`` (Hz); per member ``state_type`` ``geometry_msgs/msg/PoseStamped``
(pose only, estimated by :mod:`.estimation`) with ``measurement_noise`` ``{position: m,
orientation: rad}`` and ``process_noise`` (input-disturbance density per input, input
units/√Hz); ``state_publisher`` (the one node whose states are taken; fleet-wide default
at the top level); the fleet's ``frame``, ``enu`` (REP-103, default) or ``ned``
(:mod:`.frames`; the goals in the file are then NED, ``Member.goal`` holds them in ENU).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
import math
import re

import numpy as np

from . import command_types, frames
from .estimation import check_pose_observable
from .lqt import check_goals, recommended_control_period
from .models import (get_model, LinearModel, model_from_dict, ModelError,
                     WORLD_POSITION_VELOCITY)
from .roster import Roster
from .safety import barrier_model_problem
from .scenario_limits import MAX_ENTITIES, ScenarioError
from .scenario_yaml import read_yaml_file
from .separation import closest_pair, radius_problem

__all__ = ['FleetError', 'Member', 'Fleet', 'fleet_of', 'load_fleet', 'ODOMETRY',
           'JOINT_STATE', 'POSE_STAMPED', 'STATE_TYPES', 'FRAMES',
           'DEFAULT_MEASUREMENT_NOISE', 'DEFAULT_PROCESS_NOISE']

ODOMETRY = 'nav_msgs/msg/Odometry'
JOINT_STATE = 'sensor_msgs/msg/JointState'
POSE_STAMPED = 'geometry_msgs/msg/PoseStamped'
#: Attitude states whose poses are refused (a yaw ``psi`` alone is estimated from poses).
TILT_STATES = ('theta', 'phi')
STATE_TYPES = (ODOMETRY, JOINT_STATE, POSE_STAMPED)
FRAMES = ('enu', 'ned')

#: Pose noise (standard deviations) a PoseStamped member has unless its fleet entry says:
#: position 2 mm (a lab motion capture), orientation 0.01 rad.
DEFAULT_MEASUREMENT_NOISE = {'position': 0.002, 'orientation': 0.01}
#: Default process noise: a white disturbance on each input k of density
#: ``DEFAULT_PROCESS_NOISE / ‖B[:, k]‖`` (input units/√Hz), i.e. 0.5 state units/s/√Hz
#: where the input acts (0.5 m/s²/√Hz on a double integrator's accelerations).
DEFAULT_PROCESS_NOISE = 0.5

#: State vectors an Odometry holds (msg_conversions.odometry_to_state): a point mass's
#: exactly; the quadcopter's with its angles on the principal branch.
_ODOMETRY_STATES = (WORLD_POSITION_VELOCITY,
                    ('x', 'y', 'z', 'psi', 'theta', 'phi', 'u', 'v', 'w', 'p', 'q', 'r'))

_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')
_TOPIC = re.compile(r'/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')
#: A user command type: an entry-point name (a ROS type name or a plain token).
_TYPE_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*')


class FleetError(ScenarioError):
    """A fleet field is missing, malformed or inconsistent (the message names it)."""


@dataclass(frozen=True)
class Member:
    """One agent or target of a fleet.

    ``state_topic``/``command_topic``/``goal_topic`` are ROS topic names (relative to
    the graph namespace unless absolute); ``command_topic`` is '' for a target, and
    ``goal`` (d,) is None for a target whose goal comes on ``goal_topic`` (and for
    agents). ``command_type`` ('' for a target) is a ROS type name;
    ``min_command_rate`` (Hz, 0: none) how often an agent's command goes out at least.
    ``measurement_noise`` (position m, orientation rad) and ``process_noise`` (du,)
    (input units/√Hz) are the Kalman filter's for a ``PoseStamped`` member (None
    otherwise); ``state_publisher`` the node whose states are taken ('' = the first heard).
    """

    name: str
    model: str
    state_topic: str
    state_type: str
    command_topic: str = ''
    goal: np.ndarray | None = None
    goal_topic: str = ''
    command_type: str = ''
    min_command_rate: float = 0.0
    measurement_noise: tuple | None = None
    process_noise: tuple | None = None
    state_publisher: str = ''


@dataclass(frozen=True)
class Fleet(Roster):
    """Agents and targets by name, their models and topics, and the run's periods (s).

    A :class:`~.roster.Roster` (``num_agents``, ``step_of`` …) whose entities are
    :class:`Member` s.
    """

    name: str
    models: dict
    agents: tuple
    targets: tuple
    control_period: float
    replan_period: float = 0.1
    emd_exponent: float = 1.0
    frame: str = 'enu'
    safety_radius: float = 0.0

    @property
    def agent_names(self) -> tuple:
        return tuple(a.name for a in self.agents)

    @property
    def target_names(self) -> tuple:
        return tuple(t.name for t in self.targets)

    @property
    def agent_models(self) -> list:
        return [a.model for a in self.agents]

    @property
    def target_models(self) -> list:
        return [t.model for t in self.targets]

    def agent_index(self, name: str) -> int:
        """Index of agent ``name``; FleetError naming the fleet's agents if none."""
        try:
            return self.agent_names.index(name)
        except ValueError:
            raise FleetError(f'fleet {self.name!r} has no agent {name!r}; its agents are '
                             f'{list(self.agent_names)}') from None


def fleet_of(scenario) -> Fleet:
    """The fleet a scenario implies.

    ``agent_<i>``, ``target_<j>`` on the sim's topics (``<name>/odom`` or ``<name>/state``,
    ``<agent>/cmd``), the scenario's goals (the sim latches the same on ``<target>/goal``).
    """
    def member(name, model_name, goal=None, agent=False):
        model = scenario.models[model_name]
        return Member(name=name, model=model_name,
                      state_topic=f'{name}/{_default_channel(model)[0]}',
                      state_type=_default_channel(model)[1],
                      command_topic=f'{name}/cmd' if agent else '',
                      command_type=(command_types.default_command_type(model) if agent
                                    else ''),
                      # A mixed swarm's goal rows are padded to the widest model.
                      goal=None if goal is None else np.array(goal[:model.state_dim],
                                                              dtype=float),
                      goal_topic='')
    return Fleet(name=scenario.name, models=dict(scenario.models),
                 agents=tuple(member(n, m, agent=True)
                              for n, m in zip(scenario.agent_names, scenario.agent_models)),
                 targets=tuple(member(n, m, g) for n, m, g in
                               zip(scenario.target_names, scenario.target_models,
                                   scenario.target_goals)),
                 control_period=scenario.control_period, replan_period=scenario.replan_period,
                 emd_exponent=scenario.emd_exponent,
                 safety_radius=getattr(scenario, 'safety_radius', 0.0))


def load_fleet(path) -> Fleet:
    """A fleet from a YAML file (read as hostile: :func:`~.scenario.read_yaml_file`)."""
    try:
        data = read_yaml_file(path, 'fleet file')
    except FleetError:
        raise
    except ScenarioError as err:
        raise FleetError(str(err)) from None
    return fleet_from_dict(data)


def fleet_from_dict(data) -> Fleet:
    """Build and validate a fleet from its YAML data (see the module docstring)."""
    if not isinstance(data, dict):
        raise FleetError(f'a fleet must be a mapping, got {type(data).__name__}')
    known = {'name', 'models', 'agents', 'targets', 'control_period', 'replan_period',
             'emd_exponent', 'frame', 'state_publisher', 'safety_radius'}
    unknown = set(map(str, data)) - known
    if unknown:
        raise FleetError(f'unknown fleet fields {sorted(unknown)}; known: {sorted(known)}')
    missing = {'agents', 'targets'} - set(data)
    if missing:
        raise FleetError(f'fleet is missing fields {sorted(missing)}')
    name = data.get('name', 'fleet')
    if not isinstance(name, str) or not name:
        raise FleetError(f'name must be a non-empty string, got {name!r}')
    models = _models(data.get('models', {}))
    publisher = _check_node_name('state_publisher', data.get('state_publisher', ''))
    agents = _members('agents', data['agents'], models, agent=True, publisher=publisher)
    targets = _members('targets', data['targets'], models, agent=False, publisher=publisher)
    if len(agents) + len(targets) > MAX_ENTITIES:
        raise FleetError(f'{len(agents)} agents + {len(targets)} targets exceed the limit of '
                         f'{MAX_ENTITIES} entities')
    seen: dict = {}
    for kind, members in (('agents', agents), ('targets', targets)):
        for i, m in enumerate(members):
            if m.name in seen:
                raise FleetError(f'{kind}[{i}].name = {m.name!r} is taken by {seen[m.name]}: '
                                 'names must be unique')
            seen[m.name] = f'{kind}[{i}]'
    _check_topic_clashes(agents, targets)
    frame = data.get('frame', 'enu')
    if frame not in FRAMES:
        raise FleetError(f'frame = {frame!r} must be one of {list(FRAMES)} (enu: REP-103 '
                         'x east, y north, z up; ned: x north, y east, z down)')
    if frame == frames.NED:
        agents, targets = _from_ned(agents, targets, models)
    used = {m.model: models[m.model] for m in (*agents, *targets)}
    if 'control_period' in data:
        period = _seconds('control_period', data['control_period'])
    else:
        period = min(recommended_control_period(used[m.model]) for m in agents)
    replan = _seconds('replan_period', data.get('replan_period', 0.1))
    steps = replan / period
    if abs(steps - round(steps)) > 1e-9 * max(1.0, steps) or round(steps) < 1:
        raise FleetError(f'replan_period = {replan} s must be a whole number of '
                         f'control_period = {period} s')
    exponent = data.get('emd_exponent', 1)
    if isinstance(exponent, bool) or exponent not in (1, 2):
        raise FleetError(f'emd_exponent must be 1 or 2, got {exponent!r}')
    radius = _safety_radius(data.get('safety_radius', 0.0), agents, targets, used)
    return Fleet(name=name, models=used, agents=agents, targets=targets,
                 control_period=period, replan_period=replan, emd_exponent=float(exponent),
                 frame=frame, safety_radius=radius)


def _safety_radius(value, agents, targets, models) -> float:
    """The fleet's ``safety_radius`` (m), refused as the module docstring says."""
    problem = radius_problem('safety_radius', value)
    if problem:
        raise FleetError(problem)
    radius = float(value)
    if radius == 0:
        return radius
    for m in agents:
        problem = barrier_model_problem(models[m.model])
        if problem:
            raise FleetError(f'safety_radius = {radius} m: agent {m.name}: {problem}')
    placed = [t for t in targets if t.goal is not None]
    distance, a, b = closest_pair(np.array([models[t.model].positions(t.goal) for t in placed])
                                  if placed else np.zeros((0, 3)))
    if distance < radius:
        raise FleetError(f'targets {placed[a].name} and {placed[b].name}: their goals are '
                         f'{distance:.6g} m apart, closer than safety_radius = {radius} m')
    return radius


def _default_channel(model: LinearModel):
    """(topic suffix, type) the sim publishes ``model``'s state on (channels.StateChannel)."""
    if tuple(model.state_names) == WORLD_POSITION_VELOCITY:
        return 'odom', ODOMETRY
    return 'state', JOINT_STATE


def _seconds(field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or value <= 0:
        raise FleetError(f'{field} must be a finite number of seconds > 0, got {value!r}')
    return float(value)


def _models(specs) -> dict:
    if not isinstance(specs, dict):
        raise FleetError(f'models must be a mapping of model names to models, got {specs!r}')
    models = {}
    for key, spec in specs.items():
        if not isinstance(key, str) or not key:
            raise FleetError(f'models: model names must be non-empty strings, got {key!r}')
        try:
            models[key] = model_from_dict(key, spec)
        except ModelError as err:
            raise FleetError(f'models: {err}') from None
    return models


def _check_name(field: str, value) -> str:
    if not isinstance(value, str) or not _TOKEN.fullmatch(value) or '__' in value:
        raise FleetError(f'{field} = {value!r} is not a ROS name token (letters, digits and '
                         'single underscores, not starting with a digit)')
    return value


def _check_topic(field: str, value) -> str:
    if not isinstance(value, str) or not _TOPIC.fullmatch(value) or '__' in value:
        raise FleetError(f'{field} = {value!r} is not a ROS topic name (tokens of letters, '
                         'digits and underscores separated by /, relative or absolute)')
    return value


def _check_node_name(field: str, value) -> str:
    if value == '':
        return value
    if not isinstance(value, str) or not _TOPIC.fullmatch(value) or '__' in value:
        raise FleetError(f'{field} = {value!r} is not a ROS node name (e.g. '
                         "'/mocap/vrpn_client'; '' or absent: the first publisher heard)")
    return value


def _rate(field: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or value < 0:
        raise FleetError(f'{field} must be a finite number of Hz >= 0 (0: no minimum), '
                         f'got {value!r}')
    return float(value)


def _positive(field: str, value, unit: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value) or value <= 0:
        raise FleetError(f'{field} must be a finite number of {unit} > 0, got {value!r}')
    return float(value)


def _measurement_noise(where: str, value) -> tuple:
    noise = dict(DEFAULT_MEASUREMENT_NOISE)
    if value is not None:
        if not isinstance(value, dict) or set(map(str, value)) - set(noise):
            raise FleetError(f'{where}.measurement_noise = {value!r} must be a mapping with '
                             f'keys among {sorted(noise)} (standard deviations: m, rad)')
        noise.update(value)
    return (_positive(f'{where}.measurement_noise.position', noise['position'], 'm'),
            _positive(f'{where}.measurement_noise.orientation', noise['orientation'], 'rad'))


def _process_noise(where: str, value, model: LinearModel) -> tuple:
    du = model.input_dim
    if value is None:
        return tuple(DEFAULT_PROCESS_NOISE / float(np.linalg.norm(model.B[:, k]))
                     for k in range(du))
    values = value if isinstance(value, list) else [value] * du
    if len(values) != du:
        raise FleetError(f'{where}.process_noise = {value!r} must be one number or {du} '
                         f'(one per input of model {model.name!r}: '
                         f'{",".join(model.input_names)})')
    return tuple(_positive(f'{where}.process_noise[{k}]', v, 'input units/√Hz')
                 for k, v in enumerate(values))


def _command_type(where: str, entry: dict, model: LinearModel, model_name: str) -> str:
    if 'command_type' not in entry:
        return command_types.default_command_type(model)
    given = entry['command_type']
    if not isinstance(given, str) or not _TYPE_NAME.fullmatch(given):
        raise FleetError(f'{where}.command_type = {given!r} is not a message type name')
    name = command_types.normalize_type_name(given)
    if name in command_types.BUILTIN_COMMAND_TYPES:
        problem = command_types.carry_problem(name, model)
        if problem:
            raise FleetError(f'{where}.command_type = {given!r} cannot carry the inputs of '
                             f'{where}.model = {model_name!r}: {problem}')
        return name
    users = command_types.user_command_types()
    if given in users:
        return given
    raise FleetError(f'{where}.command_type = {given!r} is neither a built-in '
                     f'{list(command_types.BUILTIN_COMMAND_TYPES)} nor registered by an '
                     f'installed package in the entry-point group '
                     f'{command_types.ENTRY_POINT_GROUP!r} {list(users)}')


def _from_ned(agents: tuple, targets: tuple, models: dict) -> tuple:
    """Check every model converts between NED and ENU; goals in the file are NED."""
    for kind, members in (('agents', agents), ('targets', targets)):
        for i, m in enumerate(members):
            try:
                frames.check_convertible(models[m.model])
            except ModelError as err:
                raise FleetError(f"frame = 'ned': {kind}[{i}].model = {m.model!r}: "
                                 f'{err}') from None
    targets = tuple(m if m.goal is None else dataclasses.replace(
        m, goal=frames.states_to_enu(models[m.model], m.goal, frames.NED)) for m in targets)
    return agents, targets


def _check_topic_clashes(agents: tuple, targets: tuple) -> None:
    """Refuse two fields naming one topic (a leading / is ignored: root namespace)."""
    seen: dict = {}
    for kind, members in (('agents', agents), ('targets', targets)):
        for m in members:
            for attr in ('state_topic', 'command_topic', 'goal_topic'):
                topic = getattr(m, attr)
                if not topic:
                    continue
                field = f'{kind}[{m.name}].{attr}'
                other = seen.get(topic.lstrip('/'))
                if other is not None:
                    raise FleetError(f'{field} = {topic!r} is also {other[0]} = {other[1]!r}: '
                                     'every topic a fleet names must be its own')
                seen[topic.lstrip('/')] = (field, topic)


def _members(kind: str, entries, models: dict, agent: bool, publisher: str = '') -> tuple:
    if not isinstance(entries, list) or not entries:
        raise FleetError(f'{kind} must be a non-empty list of mappings, got {entries!r}')
    known = {'name', 'model', 'state_topic', 'state_type', 'measurement_noise',
             'process_noise', 'state_publisher'}
    known |= ({'command_topic', 'command_type', 'min_command_rate'} if agent
              else {'goal', 'goal_topic'})
    members = []
    for i, entry in enumerate(entries):
        where = f'{kind}[{i}]'
        if not isinstance(entry, dict):
            raise FleetError(f'{where} must be a mapping, got {entry!r}')
        unknown = set(map(str, entry)) - known
        if unknown:
            raise FleetError(f'{where} has unknown fields {sorted(unknown)}; known: '
                             f'{sorted(known)}')
        for required in ('name', 'model'):
            if required not in entry:
                raise FleetError(f'{where} is missing {required!r}')
        name = _check_name(f'{where}.name', entry['name'])
        model_name = entry['model']
        if not isinstance(model_name, str):
            raise FleetError(f'{where}.model must be a model name, got {model_name!r}')
        if model_name not in models:
            try:
                models[model_name] = get_model(model_name)
            except ModelError:
                raise FleetError(f'{where}.model = {model_name!r} is neither in models '
                                 f'{sorted(models)} nor a built-in') from None
        model = models[model_name]
        suffix, default_type = _default_channel(model)
        state_type = command_types.normalize_type_name(
            str(entry.get('state_type', default_type)))
        if state_type not in STATE_TYPES:
            raise FleetError(f'{where}.state_type = {entry["state_type"]!r} must be one of '
                             f'{list(STATE_TYPES)}')
        if state_type == ODOMETRY and tuple(model.state_names) not in _ODOMETRY_STATES:
            raise FleetError(f'{where}.state_type = {ODOMETRY!r} cannot hold the state of '
                             f'model {model_name!r} ({",".join(model.state_names)}); use '
                             f'{JOINT_STATE!r}')
        state_topic = _check_topic(f'{where}.state_topic',
                                   entry.get('state_topic', f'{name}/{suffix}'))
        fields = dict(name=name, model=model_name, state_topic=state_topic,
                      state_type=state_type,
                      state_publisher=_check_node_name(f'{where}.state_publisher',
                                                       entry.get('state_publisher',
                                                                 publisher)))
        if state_type == POSE_STAMPED:
            tilts = [n for n in TILT_STATES if n in model.state_names]
            if tilts:
                raise FleetError(
                    f'{where}.state_type = {POSE_STAMPED!r}: model {model_name!r} has roll and '
                    f'pitch states ({",".join(tilts)}), and poses of such a model are not '
                    'supported: a quadcopter estimated from poses diverged when flown '
                    f'(docs/VEHICLES.md); publish {ODOMETRY!r} or {JOINT_STATE!r}')
            try:
                check_pose_observable(model, what=f'{where}.state_type = {POSE_STAMPED!r}')
            except ModelError as err:
                raise FleetError(str(err)) from None
            fields['measurement_noise'] = _measurement_noise(where,
                                                             entry.get('measurement_noise'))
            fields['process_noise'] = _process_noise(where, entry.get('process_noise'), model)
        else:
            for noise in ('measurement_noise', 'process_noise'):
                if noise in entry:
                    raise FleetError(f'{where}.{noise} is for state_type {POSE_STAMPED!r} '
                                     f'(estimated states); {where}.state_type is '
                                     f'{state_type!r}')
        if agent:
            fields['command_topic'] = _check_topic(f'{where}.command_topic',
                                                   entry.get('command_topic', f'{name}/cmd'))
            fields['command_type'] = _command_type(where, entry, model, model_name)
            fields['min_command_rate'] = _rate(f'{where}.min_command_rate',
                                               entry.get('min_command_rate', 0.0))
        else:
            if 'goal' in entry:
                try:
                    goal = check_goals(model, np.array(entry['goal'], dtype=float),
                                       f'{where}.goal')
                except (TypeError, ValueError) as err:
                    raise FleetError(f'{where}.goal = {entry["goal"]!r}: {err}') from None
                fields['goal'] = np.array(goal, dtype=float)
                if 'goal_topic' in entry:
                    raise FleetError(f'{where} gives both goal and goal_topic; one of them')
            else:
                fields['goal_topic'] = _check_topic(f'{where}.goal_topic',
                                                    entry.get('goal_topic', f'{name}/goal'))
        members.append(Member(**fields))
    return tuple(members)
