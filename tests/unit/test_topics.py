# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The topic table: README shows it; names resolve in the graph namespace."""

from pathlib import Path

from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.ros import topics
from dot_assign_ros.tools.runner import GraphRun
import pytest


ROOT = Path(__file__).resolve().parents[2]


def test_readme_topic_table_is_the_code_table():
    readme = (ROOT / 'README.md').read_text()
    table = topics.markdown_table()
    assert table in readme, 'README.md: paste topics.markdown_table() into The node graph'
    # Every row of the table is a topic of the code, and every topic has a row.
    rows = [line for line in readme.splitlines() if line.startswith('| `')
            and line.split('|')[1].strip().strip('`') in
            {t.name.replace('{', '<').replace('}', '>') for t in topics.TABLE}]
    assert len(rows) == len(topics.TABLE)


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
