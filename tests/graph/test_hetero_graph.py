# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A mixed swarm through the node graph: quadcopters and double integrators, both sides.

Real processes over Fast DDS (sim_node lockstep, assignment_node, controllers,
recorder) in their own ROS_DOMAIN_ID; each entity's state travels on its model's
topics (Odometry, plus JointState for the quadcopter's attitude), each agent's command
in its model's message. The run equals the ROS-free reference simulator and the bag's
analysis equals the live summary.
"""

from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.core.simulator import simulate
from dot_assign_ros.tools import analysis
from dot_assign_ros.tools.runner import GraphRun, RunStatus
import numpy as np

from ..rosutil import close, timed_live_run, unclean_exits


def test_mixed_6v6_graph_equals_reference_and_its_bag_analysis_equals_live(domain_id,
                                                                           tmp_path):
    scenario = builtin_scenario('mixed', 6, seed=1, duration=0.2)
    assert set(scenario.agent_models) == set(scenario.target_models) == {
        'quadcopter', 'double_integrator'}
    reference = simulate(scenario, 'emd', 'digital')
    bag = tmp_path / 'mixed'
    run = GraphRun(scenario, 'emd', domain_id=domain_id, bag=bag, bag_storage='mcap',
                   log_dir=tmp_path / 'logs')
    result = run.run(timeout=240)
    assert result.status == RunStatus.SUCCEEDED, (result.message, run.log_tail('sim'))
    assert not unclean_exits(result), result.exit_codes
    assert result.final_assignment == reference.final_assignment
    assert close(result.total_cost, reference.total_cost, 1e-6), \
        (result.total_cost, reference.total_cost)
    np.testing.assert_allclose(result.agent_costs, reference.cumulative_cost[-1], rtol=1e-6)
    assert close(result.predicted_optimum, reference.predicted_optimum, 1e-6)
    assert result.switches == reference.switches
    assert result.summary.plans == len(reference.plans) == 2
    assert result.summary.steps == scenario.num_steps

    found = analysis.analyze_bag(bag)
    assert found.complete and found.steps_analyzed == scenario.num_steps
    assert close(found.total_cost, result.total_cost, 1e-6), \
        (found.total_cost, result.total_cost)
    np.testing.assert_allclose(found.final_costs, result.agent_costs, rtol=1e-6)
    assert close(found.predicted_optimum, result.predicted_optimum, 1e-6)
    assert found.final_assignment == result.final_assignment
    assert found.switches == result.switches
    differences = found.live_differences()
    assert differences['total_cost'] <= 1e-6 and differences['agent_costs'] <= 1e-6


def test_mixed_swarm_flies_live_with_timed_commands(domain_id, tmp_path):
    """Live timing over a mixed fleet flies it: one plan, no switch, no loss, stable.

    Quadcopters (12 states, 4 inputs) and double integrators (6, 3) on both sides, each
    state on its own model's message. The assignment node plans once over padded rows,
    as the world's; each controller carries its own and its target's states with their
    own models. Commands are timed (the quadcopter's design tolerates 2.54 ms: see
    test_sim_live). The cost stays within 3x of the ideal loop with the same delay
    (measured 0.79x, 0.93x and 1.67x in three runs); bench_live.py measures it.
    """
    scenario = builtin_scenario('mixed', 4, seed=1, duration=2.0)
    assert len({scenario.models[m].state_dim for m in scenario.agent_models}) == 2
    result, ideal, logs = timed_live_run(scenario, domain_id, tmp_path)
    assert result.status == RunStatus.SUCCEEDED, (result.message, logs)
    s = result.summary
    print(f'mixed live: {s.late_commands} late; cost / ideal '
          f'{result.total_cost / result.predicted_optimum / ideal:.4f}')
    assert s.plans == 1 and s.switches == 0 and not s.lost_agents, s
    assert result.total_cost / result.predicted_optimum < 3 * ideal, (ideal, s)
    assert 'Traceback' not in ''.join(logs.values()), logs
