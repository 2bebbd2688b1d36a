# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The graph with the sparse backend publishes the certified optimum."""

from dot_assign_ros.core.scenario import builtin_scenario
import pytest

from ..rosutil import unclean_exits


def test_graph_with_the_sparse_backend_publishes_the_certified_optimum(domain_id):
    """Real processes over Fast DDS: the assignment node plans with backend sparse."""
    from dot_assign_ros.core.simulator import simulate
    from dot_assign_ros.tools.runner import GraphRun, RunStatus
    scenario = builtin_scenario('double_integrator', 5, targets=7, seed=6, duration=0.4)
    reference = simulate(scenario, 'dyn', 'digital', backend='scipy')
    result = GraphRun(scenario, 'dyn', domain_id=domain_id, backend='sparse').run(timeout=180)
    assert result.status == RunStatus.SUCCEEDED, result.message
    assert not unclean_exits(result), result.exit_codes
    plan = result.plans[0]
    assert plan.solver == 'sparse'
    assert set(plan.certificate) == {'dual_objective', 'worst_reduced_cost', 'gap_bound',
                                     'pricing_rounds'}
    assert plan.certificate['gap_bound'] <= 1e-9 * plan.predicted_cost
    assert plan.predicted_cost == pytest.approx(reference.predicted_optimum, rel=1e-12)
    assert plan.assignment == reference.plans[0].assignment
