# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Scenarios from .npz files: exact round trips, the same plans as YAML, hostile files refused."""

import io
import json
import zipfile

from dot_assign_ros import cli
from dot_assign_ros.core.scenario import (load_scenario, MAX_ENTITIES, paper_double_integrator,
                                          paper_quadcopter, PlanningScenario, Scenario,
                                          ScenarioError)
from dot_assign_ros.core.scenario_npz import MAX_NPZ_BYTES
import numpy as np
import pytest
import yaml

from .test_scenario import assert_same_scenario, heterogeneous


def _fields(scenario=None) -> dict:
    """The .npz members of a small valid double-integrator scenario (models left out)."""
    scenario = scenario or paper_double_integrator(3, 2, seed=5, duration=0.2)
    return dict(name=np.array(scenario.name),
                agent_models=np.array(scenario.agent_models),
                target_models=np.array(scenario.target_models),
                agent_states=scenario.agent_states, target_states=scenario.target_states,
                target_goals=scenario.target_goals,
                control_period=np.array(scenario.control_period),
                duration=np.array(scenario.duration))


def _swarm(n: int, m: int, seed: int) -> PlanningScenario:
    """n double integrators against m, beyond the graph's limit if need be."""
    rng = np.random.default_rng(seed)
    return PlanningScenario(
        name='big', models=paper_double_integrator(1).models,
        agent_models=['double_integrator'] * n, target_models=['double_integrator'] * m,
        agent_states=rng.uniform(-1000, 1000, (n, 6)),
        target_states=rng.uniform(-1000, 1000, (m, 6)), target_goals=np.zeros((m, 6)))


def _write(path, **fields):
    with open(path, 'wb') as stream:
        np.savez(stream, **fields)        # allow_pickle: an object array goes in as a pickle
    return path


def _npy(header: dict, data: bytes) -> bytes:
    buffer = io.BytesIO()
    np.lib.format.write_array_header_1_0(buffer, header)
    return buffer.getvalue() + data


def _with_member(path, name: str, content: bytes):
    """A copy of the .npz at ``path`` with member ``name`` replaced by ``content``."""
    with zipfile.ZipFile(path) as archive:
        members = {info.filename: archive.read(info) for info in archive.infolist()}
    members[name] = content
    with zipfile.ZipFile(path, 'w') as archive:
        for key, value in members.items():
            archive.writestr(key, value)
    return path


@pytest.mark.parametrize('make', [
    heterogeneous,                                  # user models, events, seed: all as JSON
    lambda: paper_double_integrator(6, 4, seed=3),  # built-ins only: models left out
    lambda: paper_quadcopter(3, 5, seed=8, capture_radius=0.25),
])
def test_npz_round_trip_is_exact(make, tmp_path):
    scenario = make()
    path = scenario.to_npz(tmp_path / 'scenario.npz')
    back = Scenario.from_npz(path)
    assert_same_scenario(scenario, back)
    assert_same_scenario(scenario, load_scenario(str(path)))
    with zipfile.ZipFile(path) as archive:
        has_models = 'models.npy' in archive.namelist()
    assert has_models == (make is heterogeneous)


def _plan(tmp_path, scenario_path, name: str, capsys) -> dict:
    out = tmp_path / f'{name}.json'
    assert cli.main(['plan', '--scenario', str(scenario_path), '--json', '--out',
                     str(out)]) == 0
    capsys.readouterr()
    plan = json.loads(out.read_text())
    del plan['timings']
    return plan


@pytest.mark.parametrize('make', [
    heterogeneous,
    lambda: paper_double_integrator(40, 35, seed=11),
])
def test_npz_and_yaml_plan_identically(make, tmp_path, capsys):
    scenario = make()
    from_yaml = _plan(tmp_path, scenario.to_yaml(tmp_path / 's.yaml'), 'yaml', capsys)
    from_npz = _plan(tmp_path, scenario.to_npz(tmp_path / 's.npz'), 'npz', capsys)
    assert from_npz == from_yaml
    assert len(from_npz['assignment']['agents']) == scenario.num_agents


def test_plan_limit_for_npz_but_graph_limit_for_scenario(tmp_path):
    n = MAX_ENTITIES // 2 + 1
    big = _write(tmp_path / 'big.npz', **_fields(_swarm(n, n - 1, seed=2)))
    with pytest.raises(ScenarioError, match=f'{n} agents \\+ {n - 1} targets exceed the limit '
                                            f'of {MAX_ENTITIES} entities'):
        load_scenario(big)
    planned = load_scenario(big, planning=True)
    assert isinstance(planned, PlanningScenario) and planned.num_agents == n


def _huge_declared_size(path):
    """The central directory says agent_states.npy is 2 GiB (nothing that large is written)."""
    data, name = bytearray(path.read_bytes()), b'agent_states.npy'
    entry = data.index(b'PK\x01\x02')                 # the central directory's entries
    while data[entry + 46:entry + 46 + len(name)] != name:
        entry = data.index(b'PK\x01\x02', entry + 4)
    data[entry + 24:entry + 28] = (2 ** 31 - 1).to_bytes(4, 'little')
    path.write_bytes(bytes(data))
    return path


def _flip_data_byte(path):
    """One byte of agent_states' data changed: the member's CRC no longer matches."""
    data = bytearray(path.read_bytes())
    at = data.index(b'agent_states.npy') + len(b'agent_states.npy') + 200
    data[at] ^= 0xFF
    path.write_bytes(bytes(data))
    return path


def _sparse_file(path):
    with open(path, 'wb') as stream:
        stream.truncate(MAX_NPZ_BYTES + 1)            # a hole: no disk, no time
    return path


def _truncated(path):
    path.write_bytes(path.read_bytes()[:700])
    return path


def _plain_npy(path):
    with open(path, 'wb') as stream:
        np.save(stream, STATES)
    return path


def _changed(**changes):
    def make(path):
        fields = _fields()
        fields.update(changes)
        return _write(path, **{k: v for k, v in fields.items() if v is not None})
    return make


def _then(make, damage):
    return lambda path: damage(make(path))


STATES = paper_double_integrator(3, 2, seed=5).agent_states

# (case, how to make the file, words the error must contain: field, then value or reason)
HOSTILE = [
    ('pickled object array', _changed(agent_models=np.array(
        ['double_integrator', 'double_integrator', None], dtype=object)),
     ['agent_models', 'object array', 'pickle']),
    ('pickled dict as a scalar', _changed(duration=np.array({'evil': 1}, dtype=object)),
     ['duration', 'object array']),
    ('1-d states', _changed(agent_states=STATES.ravel()),
     ['agent_states', 'shape (18,)', '2-d']),
    ('states of the wrong width', _changed(agent_states=STATES[:, :5]),
     ['agent_states', 'shape (3, 6)', 'got (3, 5)']),
    ('fewer rows than models', _changed(agent_states=STATES[:2]),
     ['agent_states', 'shape (3, 6)', 'got (2, 6)']),
    ('NaN', _changed(target_states=np.array([[0, 0, np.nan, 0, 0, 0], [0.0] * 6])),
     ['target_states[0][2]', 'nan']),
    ('infinite goal', _changed(target_goals=np.array([[np.inf, 0, 0, 0, 0, 0], [0.0] * 6])),
     ['target_goals[0][0]', 'inf']),
    ('states as strings', _changed(agent_states=STATES.astype(str)),
     ['agent_states', 'dtype <U', 'numbers']),
    ('states as complex', _changed(agent_states=STATES.astype(complex)),
     ['agent_states', 'complex128', 'numbers']),
    ('model names as bytes', _changed(target_models=np.array([b'double_integrator'] * 2)),
     ['target_models', '|S17', 'unicode strings']),
    ('model names as numbers', _changed(target_models=np.array([1, 2])),
     ['target_models', 'int64', 'unicode strings']),
    ('duration as text', _changed(duration=np.array('long')), ['duration', '<U4', 'a number']),
    ('duration as an array', _changed(duration=np.array([1.0, 2.0])),
     ['duration', 'shape (2,)', '0-d']),
    ('bool capture radius', _changed(capture_radius=np.array(True)),
     ['capture_radius', 'bool', 'a number']),
    ('float seed', _changed(seed=np.array(1.5)), ['seed', 'float64', 'an integer']),
    ('negative duration', _changed(duration=np.array(-1.0)), ['duration', '> 0', '-1.0']),
    ('missing target_goals', _changed(target_goals=None), ['missing fields', 'target_goals']),
    ('unknown field', _changed(agent_speed=np.array(3.0)),
     ['unknown scenario fields', 'agent_speed.npy']),
    ('user model without models', _changed(agent_models=np.array(['di', 'di', 'di'])),
     ["agent_models[0] = 'di'", 'not a built-in', 'models']),
    ('models not JSON', _changed(models=np.array('{double_integrator')),
     ['models', 'not JSON']),
    ('models naming no model', _changed(models=np.array(json.dumps({'double_integrator': 7}))),
     ['models', 'double_integrator', '7']),
    ('events not JSON', _changed(events=np.array('[{')), ['events', 'not JSON']),
    ('bad event', _changed(events=np.array(json.dumps([{'time': 0.1, 'type': 'boom'}]))),
     ['events[0].type', 'boom']),
    ('header declares 10^9 rows', lambda p: _with_member(
        _changed()(p), 'agent_states.npy',
        _npy({'descr': '<f8', 'fortran_order': False, 'shape': (10 ** 9, 6)}, bytes(144))),
     ['agent_states', 'shape (1000000000, 6)', '48000000000 bytes', '144 data bytes']),
    ('npy with no header', lambda p: _with_member(_changed()(p), 'duration.npy', b'\x93NUM'),
     ['duration', 'cannot be read', 'magic string']),
    ('huge declared size (zip bomb)', _then(_changed(), _huge_declared_size),
     ['declares', 'agent_states.npy: 2147483647', f'limit of {MAX_NPZ_BYTES}']),
    ('corrupted data (CRC)', _then(_changed(), _flip_data_byte),
     ['agent_states', 'cannot be read', 'CRC']),
    ('truncated file', _then(_changed(), _truncated), ['not a readable .npz']),
    ('a .npy, not a .npz', _plain_npy, ['not a readable .npz']),
    ('file too large', _sparse_file, [f'{MAX_NPZ_BYTES + 1} bytes', 'larger than the .npz']),
]


@pytest.mark.parametrize('case, make, words', HOSTILE, ids=[case[0] for case in HOSTILE])
def test_hostile_npz_is_refused_by_name(case, make, words, tmp_path):
    path = make(tmp_path / 'hostile.npz')
    with pytest.raises(ScenarioError) as err:
        load_scenario(path, planning=True)
    message = str(err.value)
    assert all(word in message for word in words), message


@pytest.mark.parametrize('case', ['pickled object array', 'huge declared size (zip bomb)',
                                  'truncated file'])
def test_cli_exits_2_on_a_hostile_npz(case, tmp_path, capsys):
    _, make, words = next(item for item in HOSTILE if item[0] == case)
    path = make(tmp_path / 'hostile.npz')
    assert cli.main(['plan', '--scenario', str(path)]) == 2
    err = capsys.readouterr().err
    assert err.startswith('dot-assign plan: error: ') and all(w in err for w in words), err


def test_npz_keeps_yaml_limit_out_of_it(tmp_path):
    """A 2.5 MB YAML is still refused; the same swarm as .npz loads (its own size rule)."""
    scenario = _swarm(6000, 6000, seed=1)
    data = scenario.to_dict()
    text = yaml.safe_dump(data)
    assert len(text) > 2 * 1024 * 1024
    (tmp_path / 'big.yaml').write_text(text)
    with pytest.raises(ScenarioError, match='larger than the limit'):
        load_scenario(tmp_path / 'big.yaml', planning=True)
    back = load_scenario(scenario.to_npz(tmp_path / 'big.npz'), planning=True)
    np.testing.assert_array_equal(back.agent_states, scenario.agent_states)
