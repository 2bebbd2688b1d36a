# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The topic table: docs/TOPICS.md shows it; names resolve in the graph namespace."""

from pathlib import Path

from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.ros import topics
from dot_assign_ros.tools.runner import GraphRun
import pytest


ROOT = Path(__file__).resolve().parents[2]


def documented_topic_table(text: str) -> list:
    """The lines of the topic table in ``text``: from its header row to the first non-row."""
    header = topics.markdown_table().splitlines()[0]
    lines = text.splitlines()
    starts = [i for i, line in enumerate(lines) if line.strip() == header]
    assert len(starts) == 1, f'expected one topic table (header {header!r}), found {len(starts)}'
    rows = []
    for line in lines[starts[0]:]:
        if not line.startswith('|'):
            break
        rows.append(line.rstrip())
    return rows


def test_documented_topic_table_is_the_code_table():
    # The table in docs/TOPICS.md has exactly the code's rows, in its order: no row missing,
    # none stale, none extra.
    documented = documented_topic_table((ROOT / 'docs' / 'TOPICS.md').read_text())
    assert documented == topics.markdown_table().splitlines(), (
        'docs/TOPICS.md: replace the topic table with topics.markdown_table()')


def test_a_stale_row_in_the_documented_table_is_caught():
    text = (ROOT / 'docs' / 'TOPICS.md').read_text()
    table = topics.markdown_table()
    stale = '| `sim/old_topic` | `std_msgs/String` | sim → nobody | reliable, volatile, depth 1 |'
    assert documented_topic_table(text.replace(table, table + '\n' + stale)) != (
        table.splitlines())
    rows = table.splitlines()
    assert documented_topic_table(text.replace(table, '\n'.join(rows[:-1]))) != rows


@pytest.mark.parametrize('namespace, expected', [
    ('', '/plan'), ('/', '/plan'), ('swarm_a', '/swarm_a/plan'),
    ('/swarm_a/', '/swarm_a/plan'), ('/a/b', '/a/b/plan')])
def test_names_resolve_in_the_graph_namespace(namespace, expected):
    assert topics.PLAN.resolve(topics.graph_namespace(namespace)) == expected
    assert topics.DIAGNOSTICS.resolve('/swarm_a') == '/diagnostics'
    assert topics.CMD.resolve('/swarm_a', agent='agent_3') == '/swarm_a/agent_3/cmd'
    assert topics.graph_namespace('/swarm_a/agent_3', 1) == '/swarm_a'
    assert topics.graph_namespace('/agent_3', 1) == ''


@pytest.mark.parametrize('namespace', ['swarm a', '1swarm', 'swarm__a', 'a//b?'])
def test_bad_namespaces_are_refused(namespace):
    scenario = builtin_scenario('double_integrator', 2, seed=0, duration=0.1)
    with pytest.raises(ValueError, match='namespace'):
        GraphRun(scenario, namespace=namespace)
