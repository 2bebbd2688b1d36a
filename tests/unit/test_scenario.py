# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Scenarios: exact YAML round trip, named refusals, and the paper's generators."""

from dot_assign_ros.core.models import get_model, model_from_dict
from dot_assign_ros.core.scenario import (builtin_scenario, Event, load_scenario, MAX_ENTITIES,
                                          paper_double_integrator, paper_quadcopter, Scenario,
                                          ScenarioError)
import numpy as np
import pytest
import yaml

ARRAYS = ('agent_states', 'target_states', 'target_goals')
SCALARS = ('name', 'duration', 'control_period', 'capture_radius', 'replan_period',
           'emd_exponent', 'seed')


def heterogeneous(**overrides):
    """A 4v3 mixed swarm with events and every optional field set."""
    di = get_model('double_integrator')
    heavy = model_from_dict('di_heavy', {'base': 'double_integrator',
                                         'R': [[10, 0, 0], [0, 10, 0], [0, 0, 10]]})
    rng = np.random.default_rng(42)
    goals = np.hstack([rng.uniform(-1000, 1000, (3, 3)), np.zeros((3, 3))])
    fields = dict(
        name='mixed', models={'double_integrator': di, 'di_heavy': heavy},
        agent_models=['double_integrator', 'di_heavy', 'di_heavy', 'double_integrator'],
        target_models=['di_heavy', 'double_integrator', 'double_integrator'],
        agent_states=rng.uniform(-5000, 5000, (4, 6)),
        target_states=rng.uniform(-1000, 1000, (3, 6)), target_goals=goals,
        duration=2.0, control_period=0.02, capture_radius=1.5, replan_period=0.2,
        emd_exponent=2, seed=42,
        events=[{'time': 1.0, 'type': 'target_appears', 'target': 2},
                {'time': 0.5, 'type': 'agent_removed', 'agent': 3}])
    fields.update(overrides)
    return Scenario(**fields)


def assert_same_scenario(a, b):
    for key in SCALARS:
        assert getattr(a, key) == getattr(b, key), key
        assert type(getattr(a, key)) is type(getattr(b, key)), key
    for key in ARRAYS:
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        assert getattr(b, key).dtype == np.float64
    assert list(a.agent_models) == list(b.agent_models)
    assert list(a.target_models) == list(b.target_models)
    assert a.events == b.events
    assert sorted(a.models) == sorted(b.models)
    for key, model in a.models.items():
        other = b.models[key]
        assert other.name == model.name
        for attr in 'ABQR':
            np.testing.assert_array_equal(getattr(other, attr), getattr(model, attr))
        assert other.position_indices == model.position_indices
        assert other.state_names == model.state_names
        assert other.input_names == model.input_names


@pytest.mark.parametrize('make', [
    heterogeneous,
    lambda: paper_double_integrator(6, 4, seed=3),
    lambda: paper_quadcopter(3, 5, seed=8, capture_radius=0.25),
])
def test_yaml_round_trip_is_exact(make, tmp_path):
    scenario = make()
    path = scenario.to_yaml(tmp_path / 'scenario.yaml')
    back = Scenario.from_yaml(path)
    assert_same_scenario(scenario, back)
    # And once more: the file written from the loaded scenario is byte-identical.
    again = back.to_yaml(tmp_path / 'again.yaml')
    assert again.read_text() == path.read_text()
    assert_same_scenario(scenario, load_scenario(str(path)))


def test_events_are_sorted_and_typed():
    scenario = heterogeneous()
    assert scenario.events == [Event(time=0.5, type='agent_removed', index=3),
                               Event(time=1.0, type='target_appears', index=2)]
    np.testing.assert_array_equal(scenario.initially_active_targets(), [True, True, False])
    assert scenario.num_steps == 100
    assert scenario.step_of(0.5) == 25


def _dict(**changes):
    data = heterogeneous().to_dict()
    data.update(changes)
    return data


def _states(shape, where=None, value=np.nan):
    array = np.zeros(shape)
    if where is not None:
        array[where] = value
    return array.tolist()


@pytest.mark.parametrize('changes,message', [
    (dict(agent_states=_states((4, 5))), r'agent_states must have shape \(4, 6\), got \(4, 5\)'),
    (dict(target_states=_states((2, 6))),
     r'target_states must have shape \(3, 6\), got \(2, 6\)'),
    (dict(target_goals=_states((3,))), r'target_goals must have shape \(3, 6\), got \(3,\)'),
    (dict(agent_states=_states((4, 6), (2, 3))), r'agent_states\[2\]\[3\] is nan'),
    (dict(target_states=_states((3, 6), (1, 0), np.inf)), r'target_states\[1\]\[0\] is inf'),
    (dict(target_goals=_states((3, 6), (0, 2), -np.inf)), r'target_goals\[0\]\[2\] is -inf'),
    (dict(agent_states=[[0.0] * 6] * 3 + [[0.0] * 5]), 'agent_states must be a list'),
    (dict(control_period=0), 'control_period must be > 0, got 0'),
    (dict(control_period=0.0), 'control_period must be > 0, got 0'),
    (dict(control_period=-1), r'control_period must be > 0, got -1'),
    (dict(control_period=float('nan')), 'control_period must be finite, got nan'),
    (dict(control_period='fast'), "control_period must be a number, got 'fast'"),
    (dict(control_period=True), 'control_period must be a number, got True'),
    (dict(duration=0), 'duration must be > 0, got 0'),
    (dict(duration=float('inf')), 'duration must be finite, got inf'),
    (dict(duration=1.01), r'duration = 1.01 s must be a whole number of control_period = 0.02'),
    (dict(replan_period=0.05), r'replan_period = 0.05 s must be a whole number'),
    (dict(replan_period=0.01), r'replan_period = 0.01 s must be a whole number'),
    (dict(capture_radius=-0.1), r'capture_radius must be ≥ 0, got -0.1'),
    (dict(emd_exponent=3), 'emd_exponent must be 1 or 2, got 3'),
    (dict(agent_models=['double_integrator', 'bicycle', 'di_heavy', 'double_integrator']),
     r"agent_models\[1\] = 'bicycle' is not in models"),
    (dict(target_models=['di_heavy', 'double_integrator', 'quadcopter']),
     r"target_models\[2\] = 'quadcopter' is not in models"),
    (dict(models={'double_integrator': 'double_integrator', 'di_heavy': 'bicycle'}),
     r"models: di_heavy = 'bicycle' is not a built-in model"),
    (dict(models={'double_integrator': 'double_integrator',
                  'di_heavy': {'base': 'double_integrator', 'R': [[0.0] * 3] * 3}}),
     r'models: di_heavy\.R must be positive definite'),
    (dict(models={'double_integrator': 'double_integrator', 'di_heavy': 'quadcopter'}),
     r"agent_states\[1\] has 6 values; model 'di_heavy' has 12 states"),
    (dict(colour='red'), r"unknown scenario fields \['colour'\]"),
    (dict(agent_states=_states((4, 6)), target_goals=[[0.0, 0, 0, 1.0, 0, 0]] * 3),
     r'target_goals\[0\].*not a rest state'),
    (dict(agent_models=[]), 'at least one agent'),
    (dict(target_models=[], target_states=[], target_goals=[], events=[]),
     'at least one target'),
    (dict(name=''), 'name must be a non-empty string'),
])
def test_bad_field_is_named_with_its_value(changes, message):
    with pytest.raises(ScenarioError, match=message):
        Scenario.from_dict(_dict(**changes))


def test_missing_fields_are_named():
    data = _dict()
    del data['target_goals']
    del data['models']
    with pytest.raises(ScenarioError, match=r"missing fields \['models', 'target_goals'\]"):
        Scenario.from_dict(data)
    with pytest.raises(ScenarioError, match='must be a mapping, got list'):
        Scenario.from_dict([1, 2])


@pytest.mark.parametrize('events,message', [
    ([{'time': 0.5, 'type': 'agent_exploded', 'agent': 0}],
     r"events\[0\]\.type must be one of .*, got 'agent_exploded'"),
    ([{'time': 0.5, 'type': 'agent_removed', 'agent': 4}],
     r'events\[0\]\.agent must be an index in \[0, 4\), got 4'),
    ([{'time': 0.5, 'type': 'agent_removed', 'agent': -1}], r'events\[0\]\.agent .* got -1'),
    ([{'time': 0.5, 'type': 'agent_removed', 'agent': True}], r'events\[0\]\.agent .* got True'),
    ([{'time': 0.5, 'type': 'target_appears', 'agent': 1}],
     r'events\[0\]\.target must be an index in \[0, 3\), got None'),
    ([{'time': 0.5, 'type': 'target_appears', 'target': 1},
      {'time': 0.0, 'type': 'agent_removed', 'agent': 1}], r'events\[1\]\.time must be > 0'),
    ([{'time': 2.0, 'type': 'agent_removed', 'agent': 1}],
     r'events\[0\]\.time = 2.0 must be before duration = 2.0'),
    ([{'time': 0.51, 'type': 'agent_removed', 'agent': 1}],
     r'events\[0\]\.time = 0.51 s must be a whole number of control_period'),
    ([{'time': 'soon', 'type': 'agent_removed', 'agent': 1}],
     r"events\[0\]\.time must be a number, got 'soon'"),
    ([{'type': 'agent_removed', 'agent': 1}], r'events\[0\]\.time must be a number, got None'),
    (['agent_removed'], r"events\[0\] must be a mapping, got 'agent_removed'"),
    (5, 'events must be a list of mappings, got 5'),
    (None, 'events must be a list of mappings, got None'),
    ({'time': 0.5, 'type': 'agent_removed', 'agent': 1}, 'events must be a list'),
])
def test_bad_events_are_named(events, message):
    with pytest.raises(ScenarioError, match=message):
        Scenario.from_dict(_dict(events=events))


def test_entity_limit():
    di = get_model('double_integrator')

    def sized(n, m):
        return Scenario(name='big', models={'double_integrator': di},
                        agent_models=['double_integrator'] * n,
                        target_models=['double_integrator'] * m,
                        agent_states=np.zeros((n, 6)), target_states=np.zeros((m, 6)),
                        target_goals=np.zeros((m, 6)))

    assert sized(MAX_ENTITIES // 2, MAX_ENTITIES // 2).num_agents == MAX_ENTITIES // 2
    with pytest.raises(ScenarioError, match=rf'1001 agents \+ 1000 targets exceed the limit '
                                            rf'of {MAX_ENTITIES}'):
        sized(1001, 1000)
    with pytest.raises(ScenarioError, match=f'exceed the limit of {MAX_ENTITIES}'):
        builtin_scenario('double_integrator', agents=MAX_ENTITIES, targets=1)


def test_yaml_file_errors(tmp_path):
    with pytest.raises(ScenarioError, match='cannot read scenario file'):
        Scenario.from_yaml(tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('name: [unclosed\n')
    with pytest.raises(ScenarioError, match='is not valid YAML'):
        Scenario.from_yaml(bad)
    with pytest.raises(ScenarioError, match='neither a file nor a built-in'):
        load_scenario(tmp_path / 'nowhere.yaml')
    listed = tmp_path / 'list.yaml'
    listed.write_text(yaml.safe_dump([1, 2]))
    with pytest.raises(ScenarioError, match='must be a mapping'):
        Scenario.from_yaml(listed)


def test_builtin_scenario_arguments():
    with pytest.raises(ScenarioError, match="model = 'bicycle'"):
        builtin_scenario('bicycle')
    for bad in (0, -3, 2.5, True):
        with pytest.raises(ScenarioError, match=f'agents must be a whole number ≥ 1, got {bad}'):
            builtin_scenario('double_integrator', agents=bad)
    with pytest.raises(ScenarioError, match='targets must be a whole number'):
        builtin_scenario('quadcopter', agents=2, targets=0)
    s = load_scenario('quadcopter')
    assert (s.num_agents, s.num_targets, s.seed) == (5, 5, 0)


# ------------------------------------------------------------------- generators

def _within(array, low, high, fill=0.9):
    """Inside [low, high] and spread over it (so the stated range is the one used)."""
    assert array.min() >= low and array.max() <= high
    assert array.min() <= low + (1 - fill) * (high - low) / 2
    assert array.max() >= high - (1 - fill) * (high - low) / 2


def test_paper_double_integrator_ranges():
    s = paper_double_integrator(60, 50, seed=4)
    assert (s.num_agents, s.num_targets) == (60, 50)
    assert s.control_period == 0.02 and s.duration == 5.0 and s.seed == 4
    _within(s.agent_states[:, :3], -1000, 1000)
    _within(s.agent_states[:, 3:], -5000, 5000)
    _within(s.target_states[:, :3], -1000, 1000)
    _within(s.target_states[:, 3:], -1000, 1000)
    _within(s.target_goals[:, :3], -1000, 1000)
    np.testing.assert_array_equal(s.target_goals[:, 3:], 0.0)


def test_paper_quadcopter_ranges():
    s = paper_quadcopter(60, 50, seed=4)
    assert s.control_period == 0.01
    for states, speed in ((s.agent_states, 500), (s.target_states, 50)):
        _within(states[:, 0:3], -100, 100)
        _within(states[:, 3:6], -2 * np.pi, 2 * np.pi)
        _within(states[:, 6:9], -speed, speed)
        _within(states[:, 9:12], -25, 25)
    _within(s.target_goals[:, :3], -100, 100)
    np.testing.assert_array_equal(s.target_goals[:, 3:], 0.0)


@pytest.mark.parametrize('factory', [paper_double_integrator, paper_quadcopter])
def test_generators_are_reproducible_by_seed(factory):
    a, b, c = factory(7, seed=11), factory(7, seed=11), factory(7, seed=12)
    for key in ARRAYS:
        np.testing.assert_array_equal(getattr(a, key), getattr(b, key))
        assert not np.array_equal(getattr(a, key), getattr(c, key))
    assert a.num_targets == 7
    override = factory(3, seed=1, duration=1.0, capture_radius=2.0)
    assert (override.duration, override.capture_radius) == (1.0, 2.0)
