# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The parameter schema: its docs, its one validator, and what the runner and CLI take from it.

That every parameter a node declares is in its schema (real nodes, in-process) is
``tests/graph/test_parameter_schema.py``.
"""

import math
from pathlib import Path
import subprocess
import sys

from dot_assign_ros.core.kinds import CommandTiming, PlanBackend, Policy, Timing, values
from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.ros import parameter_schema as schema
from dot_assign_ros.ros.parameter_schema import ParameterError
from dot_assign_ros.tools.runner import GraphRun
import pytest

ROOT = Path(__file__).resolve().parents[2]


def test_parameters_md_is_the_schema():
    """docs/PARAMETERS.md is what ``python -m dot_assign_ros.ros.parameter_schema`` prints."""
    generated = subprocess.run([sys.executable, '-m', 'dot_assign_ros.ros.parameter_schema'],
                               capture_output=True, text=True, check=True, cwd=ROOT).stdout
    assert generated == schema.markdown()
    assert (ROOT / 'docs' / 'PARAMETERS.md').read_text() == generated, \
        'regenerate: python -m dot_assign_ros.ros.parameter_schema > docs/PARAMETERS.md'


def test_every_parameter_has_a_row_in_its_nodes_table():
    text = schema.markdown()
    for node, (_, entries) in schema.NODES.items():
        table = text.split(f'## {node}\n', 1)[1].split('\n## ', 1)[0]
        rows = [line for line in table.splitlines() if line.startswith('| `')]
        assert [row.split('`')[1] for row in rows] == [p.name for p in entries], node


def test_the_schema_imports_no_rclpy():
    code = ('import sys, dot_assign_ros.ros.parameter_schema; '
            'print(sorted(m for m in sys.modules '
            'if m.split(".")[0] in ("rclpy", "rcl_interfaces")))')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         check=True, cwd=ROOT).stdout
    assert out.strip() == '[]', out


def test_names_are_unique_and_shared_entries_written_once():
    """A name two nodes take is one entry, except where the schema says it means another thing."""
    for node, (_, entries) in schema.NODES.items():
        names = [p.name for p in entries]
        assert len(names) == len(set(names)), node
    differing = set()
    by_name: dict = {}
    for node, (_, entries) in schema.NODES.items():
        for p in entries:
            if by_name.setdefault(p.name, p) != p:
                differing.add(p.name)
    # The sim's exit_when_done is its own (stop once the summary is out); the recorder's
    # scenario defaults to '' (discovery only).
    assert differing == {'exit_when_done', 'scenario'}, differing
    for shared in (schema.TIMING, schema.WORLD_FRAME, schema.AGENTS, schema.TARGETS,
                   schema.SEED, schema.COMMAND_DELAY, schema.FLEET):
        users = [node for node, (_, entries) in schema.NODES.items() if shared in entries]
        assert len(users) >= 2, (shared.name, users)


def test_choices_are_the_cores_kinds():
    assert schema.entry(schema.ASSIGNMENT, 'policy').choices == values(Policy)
    assert schema.entry(schema.ASSIGNMENT, 'backend').choices == values(PlanBackend)
    assert schema.TIMING.choices == values(Timing)
    assert schema.entry(schema.SIM, 'command_timing').choices == values(CommandTiming)


def test_run_time_parameters_are_the_sims_two():
    run_time = {(node, p.name) for node, (_, entries) in schema.NODES.items()
                for p in entries if p.run_time}
    assert run_time == {('sim', 'real_time_factor'), ('sim', 'command_timeout')}


def test_defaults_are_allowed_and_typed():
    for node, (_, entries) in schema.NODES.items():
        for p in entries:
            assert p.problem(p.default) is None, (node, p.name)
            assert p.type_name in ('bool', 'int', 'float', 'str', 'str[]'), (node, p.name)


# (schema, name, refused value, what the message must say)
REFUSED = [
    (schema.ASSIGNMENT, 'policy', 'greedy',
     "parameter policy must be one of ('dyn', 'emd'), got 'greedy'"),
    (schema.ASSIGNMENT, 'backend', 'cplex',
     "parameter backend must be one of ('pot', 'scipy', 'sparse', 'auto'), got 'cplex'"),
    (schema.SIM, 'timing', 'soon', "parameter timing must be one of ('lockstep', 'live'), "
                                   "got 'soon'"),
    (schema.SIM, 'command_timing', 'soon', 'parameter command_timing must be one of '
                                           "('arrival', 'stamp'), got 'soon'"),
    (schema.SIM, 'command_timeout', 0.0, 'parameter command_timeout must be finite and > 0, '
                                         'got 0.0'),
    (schema.SIM, 'command_timeout', -1.0, 'parameter command_timeout must be finite and > 0, '
                                          'got -1.0'),
    (schema.SIM, 'command_timeout', math.inf, 'parameter command_timeout must be finite and '
                                              '> 0, got inf'),
    (schema.SIM, 'real_time_factor', math.nan, 'parameter real_time_factor must be finite and '
                                               '> 0, got nan'),
    (schema.SIM, 'real_time_factor', True, 'parameter real_time_factor must be a number, '
                                           'got True'),
    (schema.SIM, 'state_rate', -0.5, 'parameter state_rate must be finite and >= 0, got -0.5'),
    (schema.SIM, 'world_lag', -0.1, 'parameter world_lag must be finite and >= 0, got -0.1'),
    (schema.ASSIGNMENT, 'command_delay', math.inf, 'parameter command_delay must be finite, '
                                                   'got inf'),
    (schema.CONTROLLER, 'state_timeout', 0.0, 'parameter state_timeout must be finite and > 0, '
                                              'got 0.0'),
    (schema.MARKERS, 'marker_rate', math.inf, 'parameter marker_rate must be finite and > 0, '
                                              'got inf'),
    (schema.RECORDER, 'drain_timeout', 0.0, 'parameter drain_timeout must be > 0, got 0.0'),
    (schema.RECORDER, 'ready_timeout', math.nan, 'parameter ready_timeout must be > 0, got nan'),
]


@pytest.mark.parametrize('entries,name,value,message', REFUSED,
                         ids=[f'{c[1]}={c[2]!r}' for c in REFUSED])
def test_the_validator_refuses_naming_parameter_and_value(entries, name, value, message):
    assert schema.entry(entries, name).problem(value) == message
    with pytest.raises(ParameterError) as raised:
        schema.check(entries, name, value)
    assert str(raised.value) == message
    assert isinstance(raised.value, ValueError)     # run_nodes: exit 2


ALLOWED = [
    (schema.SIM, 'timing', 'live'), (schema.SIM, 'command_timeout', 1e-9),
    (schema.SIM, 'state_rate', 0.0), (schema.SIM, 'world_lag', 0.0),
    (schema.ASSIGNMENT, 'command_delay', -1.0), (schema.ASSIGNMENT, 'backend', 'sparse'),
    (schema.RECORDER, 'ready_timeout', math.inf), (schema.SIM, 'real_time_factor', 3),
]


@pytest.mark.parametrize('entries,name,value', ALLOWED,
                         ids=[f'{c[1]}={c[2]!r}' for c in ALLOWED])
def test_the_validator_takes_the_edges_of_its_ranges(entries, name, value):
    assert schema.check(entries, name, value) == value


def test_declared_keeps_the_other_timings_parameters_out():
    lockstep = {p.name for p in schema.declared(schema.SIM, Timing.LOCKSTEP)}
    live = {p.name for p in schema.declared(schema.SIM, Timing.LIVE)}
    assert 'state_rate' in live - lockstep and 'command_timeout' in lockstep & live
    assert lockstep < live


def test_the_runner_checks_its_choices_and_names_against_the_schema(tmp_path):
    scenario = builtin_scenario('double_integrator', 2, seed=0, duration=0.2)
    with pytest.raises(ValueError, match="parameter policy must be one of .*got 'greedy'"):
        GraphRun(scenario, policy='greedy', log_dir=tmp_path)
    run = GraphRun(scenario, log_dir=tmp_path, timing='live',
                   sim_parameters={'command_timing': 'soon'})
    with pytest.raises(ValueError, match="parameter command_timing must be one of .*'soon'"):
        run.commands()
    run = GraphRun(scenario, log_dir=tmp_path, sim_parameters={'state_rat': 5.0})
    with pytest.raises(ValueError, match='state_rat is not a parameter of this node'):
        run.commands()
    argv = GraphRun(scenario, log_dir=tmp_path, timing='live',
                    sim_parameters={'state_rate': 100.0}).commands()['sim']
    assert 'state_rate:=100.0' in argv and 'timing:=live' in argv


def test_the_cli_offers_the_schemas_choices():
    proc = subprocess.run([sys.executable, '-m', 'dot_assign_ros.cli', 'run', '--policy',
                           'greedy'], capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2
    assert "invalid choice: 'greedy' (choose from 'dyn', 'emd')" in proc.stderr or \
        "invalid choice: 'greedy' (choose from dyn, emd)" in proc.stderr, proc.stderr
