# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The node graph over Fast DDS reproduces the core's reference simulator.

Every test starts real processes (sim_node, assignment_node, controllers) in
its own ROS_DOMAIN_ID and compares the run's summary with the ROS-free
reference simulator in digital mode on the same scenario.
"""

import math

from diagnostic_msgs.msg import DiagnosticArray
from dot_assign_ros import msg_conversions as conv
from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.core.simulator import simulate
from dot_assign_ros.ros import qos
from dot_assign_ros.tools.runner import GraphRun, RunStatus
from geometry_msgs.msg import AccelStamped, WrenchStamped
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ..rosutil import close, Observer, unclean_exits


def _check_against_reference(result, scenario, policy):
    reference = simulate(scenario, policy, 'digital')
    assert result.status == RunStatus.SUCCEEDED, result.message
    assert not unclean_exits(result), result.exit_codes
    assert result.final_assignment == reference.final_assignment
    # The graph flies the reference's arithmetic: equal to 1e-12 (bit-equal so far).
    assert close(result.total_cost, reference.total_cost, 1e-12), \
        (result.total_cost, reference.total_cost)
    np.testing.assert_allclose(result.agent_costs, reference.cumulative_cost[-1], rtol=1e-12)
    assert result.switches == reference.switches
    assert close(result.predicted_optimum, reference.predicted_optimum, 1e-12)
    assert close(result.summary.predicted_optimum, reference.predicted_optimum, 1e-12)
    assert result.summary.steps == scenario.num_steps
    assert result.summary.plans == len(reference.plans)
    assert len(result.captures) == len(reference.captures)
    return reference


def test_dyn_graph_equals_reference_and_plans_once(domain_id):
    scenario = builtin_scenario('double_integrator', 4, seed=3, duration=1.0)
    result = GraphRun(scenario, 'dyn', domain_id=domain_id).run(timeout=120)
    reference = _check_against_reference(result, scenario, 'dyn')
    assert len(result.plans) == 1 and result.summary.plans == 1
    assert result.plans[0].assignment == reference.plans[0].assignment
    assert close(result.plans[0].predicted_cost, reference.predicted_optimum, 1e-12)
    # Without captures the dyn run accrues the predicted optimum minus what is left to go.
    assert close(result.total_cost + result.remaining_cost, result.predicted_optimum, 1e-9)


def test_emd_graph_equals_reference_switches_too(domain_id):
    scenario = builtin_scenario('double_integrator', 6, seed=11, duration=1.0)
    reference = simulate(scenario, 'emd', 'digital')
    assert reference.switches > 0, 'pick a seed where the EMD baseline switches'
    result = GraphRun(scenario, 'emd', domain_id=domain_id).run(timeout=180)
    _check_against_reference(result, scenario, 'emd')
    assert len(result.plans) == len(reference.plans) == scenario.num_steps // 5


def test_quadcopter_graph_equals_reference(domain_id):
    scenario = builtin_scenario('quadcopter', 2, seed=4, duration=0.2)
    # The attitudes are drawn in ±2π: only the JointState channel carries them exactly.
    assert np.abs(scenario.agent_states[:, 3:6]).max() > math.pi / 2
    result = GraphRun(scenario, 'dyn', domain_id=domain_id).run(timeout=120)
    _check_against_reference(result, scenario, 'dyn')


def test_more_targets_than_agents(domain_id):
    scenario = builtin_scenario('double_integrator', 2, targets=3, seed=5, duration=0.4)
    result = GraphRun(scenario, 'dyn', domain_id=domain_id,
                      controller_processes=2).run(timeout=120)
    _check_against_reference(result, scenario, 'dyn')
    assert len(result.plans[0].unassigned_targets) == 1


def test_topics_carry_what_they_should(domain_id):
    scenario = builtin_scenario('double_integrator', 2, seed=6, duration=0.2)
    quad = builtin_scenario('quadcopter', 1, seed=6, duration=0.05)
    for sc, command_type in ((scenario, AccelStamped), (quad, WrenchStamped)):
        observer = Observer(domain_id)
        try:
            observer.subscribe(Odometry, '/agent_0/odom', qos.STATE)
            observer.subscribe(Odometry, '/target_0/odom', qos.STATE)
            observer.subscribe(command_type, '/agent_0/cmd', qos.COMMAND_IN)  # every one
            observer.subscribe(DiagnosticArray, '/agent_0/assigned_target', qos.LATCHED)
            observer.subscribe(DiagnosticArray, '/plan', qos.PLANS)
            observer.subscribe(Clock, '/clock', qos.CLOCK)
            if sc is quad:
                observer.subscribe(JointState, '/agent_0/state', qos.STATE)
            # The sim's first step waits until the observer hears every topic: on a loaded
            # machine discovery can take longer than the graph's own start.
            observer.report_ready('observer')
            run = GraphRun(sc, 'dyn', domain_id=domain_id, ready_names=['observer'])
            result = run.run(timeout=120)
            assert result.status == RunStatus.SUCCEEDED, result.message
            steps = sc.num_steps
            assert observer.wait_for(lambda m: len(m['/agent_0/cmd']) >= steps, 30.0), \
                len(observer.messages['/agent_0/cmd'])
            model = sc.models[sc.agent_models[0]]
            odoms = observer.messages['/agent_0/odom']
            assert odoms and all(o.header.frame_id == 'map' for o in odoms)
            assert all(o.child_frame_id == 'agent_0/base_link' for o in odoms)
            stamps = [conv.stamp_to_step(o.header.stamp, sc.control_period) for o in odoms]
            assert stamps == sorted(stamps) and stamps[0] == 0
            commands = observer.messages['/agent_0/cmd']
            assert [conv.stamp_to_step(c.header.stamp, sc.control_period)
                    for c in commands] == list(range(steps))
            reference = simulate(sc, 'dyn', 'digital')
            first = conv.msg_to_command(commands[0], model)
            x0, y0 = sc.agent_states[0], sc.target_states[reference.final_assignment[0]]
            g0 = sc.target_goals[reference.final_assignment[0]]
            from dot_assign_ros.core.planning import Pricing
            lqt = Pricing(sc.models, 'digital', sc.control_period).pair(sc.agent_models[0],
                                                                        sc.target_models[0])
            np.testing.assert_allclose(first, lqt.control(x0[None], y0[None], g0[None])[0],
                                       rtol=1e-12)
            plans = observer.messages['/plan']
            assert len(plans) == 1
            target = observer.messages['/agent_0/assigned_target'][-1]
            assert target.status[1].message == f'target_{reference.final_assignment[0]}'
            assert observer.wait_for(lambda m: m['/clock'] and conv.stamp_to_seconds(
                m['/clock'][-1].clock) == pytest.approx(sc.duration), 30.0), \
                conv.stamp_to_seconds(observer.messages['/clock'][-1].clock)
            if sc is quad:
                states = observer.messages['/agent_0/state']
                np.testing.assert_array_equal(conv.joint_state_to_state(states[0], model),
                                              sc.agent_states[0])
        finally:
            observer.close()
