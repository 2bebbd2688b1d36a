# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A namespace moves a whole graph.

Two graphs run at once in one ROS domain under two namespaces; each must equal its own
reference run exactly and nothing may cross (no dropped messages, every graph topic
under its namespace).
"""

from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.core.simulator import simulate
from dot_assign_ros.tools.runner import GraphRun, RunStatus

from ..rosutil import close, Observer


def test_two_namespaced_graphs_in_one_domain_never_cross(domain_id):
    scenarios = {'/swarm_a': builtin_scenario('double_integrator', 2, seed=21, duration=0.4),
                 '/swarm_b': builtin_scenario('double_integrator', 3, 2, seed=22,
                                              duration=0.4)}
    observer = Observer(domain_id)
    runs = {ns: GraphRun(sc, 'dyn', domain_id=domain_id, namespace=ns)
            for ns, sc in scenarios.items()}
    codes = {}
    try:
        for run in runs.values():
            run.start()
        finished = {ns: run.wait(180) for ns, run in runs.items()}
        seen = observer.node.get_topic_names_and_types()
    finally:
        for ns, run in runs.items():
            codes[ns] = run.stop()
        observer.close()
    for ns, run in runs.items():
        assert finished[ns], run._failure
        result = run.result(RunStatus.SUCCEEDED, codes[ns])
        assert result.status == RunStatus.SUCCEEDED, result.message
        reference = simulate(scenarios[ns], 'dyn', 'digital')
        assert result.summary.agents == scenarios[ns].num_agents
        assert close(result.total_cost, reference.total_cost, 1e-12)
        assert result.final_assignment == reference.final_assignment
        assert result.summary.dropped_messages == 0
        assert len(result.plans) == 1
    names = {name for name, _ in seen}
    assert '/swarm_a/plan' in names and '/swarm_b/sim/summary' in names
    assert '/swarm_b/agent_2/cmd' in names and '/swarm_a/agent_2/cmd' not in names
    stray = sorted(n for n in names if not n.startswith(('/swarm_a/', '/swarm_b/'))
                   and n not in ('/diagnostics', '/rosout', '/parameter_events'))
    assert stray == [], stray
