# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Live timing in the core, and fleet files.

Propagation under held commands, the live controller, the roster, newest states (the nodes
themselves: tests/graph/test_live.py).
"""

from __future__ import annotations

import math

from dot_assign_ros.core.fleet import fleet_of, FleetError, load_fleet
from dot_assign_ros.core.kinds import Mode
from dot_assign_ros.core.live import (CommandHistory, Exponentials, LiveController, NewestStates,
                                      propagate_agent, propagate_target)
from dot_assign_ros.core.lqt import zoh_discretize
from dot_assign_ros.core.models import get_model, model_from_dict
from dot_assign_ros.core.planning import Pricing
from dot_assign_ros.core.run import LiveRoster, ReplanSchedule
from dot_assign_ros.core.scenario import builtin_scenario
import numpy as np
import pytest
import yaml


PERIOD = 0.02                      # control period (s) of the fleet
#: A double integrator with a far gentler position weight than the paper's (4 vs 10³): its
#: LQT (ω ≈ 1.4 rad/s) tolerates the command latency of a loaded 2-core machine, which
#: reaches a few hundred ms (delay margin ≈ 0.6 s).
MODEL_SPEC = {'base': 'double_integrator', 'Q': np.diag([4.0] * 3 + [0.0] * 3).tolist()}
MODEL = model_from_dict('gentle_di', MODEL_SPEC)


def _fleet_file(tmp_path, agents, targets, goals_in_file=True, member=None):
    """A fleet YAML with agents/targets by name (double integrators), goals of targets.

    ``member``: fields every agent and target has, a function of its name.
    """
    extra = member or (lambda name: {})
    fleet = {'name': 'test_world', 'control_period': PERIOD,
             'models': {MODEL.name: MODEL_SPEC},
             'agents': [{'name': a, 'model': MODEL.name, **extra(a)} for a in agents],
             'targets': [{'name': t, 'model': MODEL.name, **extra(t),
                          **({'goal': g.tolist()} if goals_in_file else {})}
                         for t, g in targets.items()]}
    path = tmp_path / 'fleet.yaml'
    path.write_text(yaml.safe_dump(fleet))
    return path


# ------------------------------------------------------------------ the core, no ROS
def _ivp(f, x0, t0, t1):
    from scipy.integrate import solve_ivp
    return solve_ivp(f, (t0, t1), x0, rtol=1e-11, atol=1e-12).y[:, -1]


@pytest.mark.parametrize('model_name', ['double_integrator', 'quadcopter'])
def test_propagate_agent_is_the_integral_under_the_held_commands(model_name):
    model = get_model(model_name)
    rng = np.random.default_rng(1)
    history = CommandHistory(model.safe_input())
    switches = [0.013, 0.031, 0.052]
    commands = [rng.normal(size=model.input_dim) for _ in switches]
    for t, u in zip(switches, commands):
        history.hold(t, u)
    x0 = rng.normal(size=model.state_dim)

    def held(t):
        k = np.searchsorted(switches, t, side='right') - 1
        return model.safe_input() if k < 0 else commands[k]
    # Oracle: RK45 segment by segment under the same piecewise-constant input.
    x, edges = x0, [0.005, *switches, 0.06]
    for a, b in zip(edges[:-1], edges[1:]):
        x = _ivp(lambda t, z, u=held(a): model.A @ z + model.B @ u, x, a, b)
    forward = propagate_agent(model, x0, 0.005, 0.06, history)
    np.testing.assert_allclose(forward, x, rtol=1e-8, atol=1e-9)
    # And back again: a state stamped after the time it is needed at.
    np.testing.assert_allclose(propagate_agent(model, forward, 0.06, 0.005, history), x0,
                               rtol=1e-8, atol=1e-9)


def test_live_controller_commands_for_the_state_when_its_command_acts():
    """The command sent at a tick is the policy's at the states carried to tick + command_delay.

    Oracle: the closed form of the double integrator (p + v τ + a τ²/2), the agent under
    the commands sent before, each held from its tick + command_delay.
    """
    model = get_model('double_integrator')
    pricing = Pricing({model.name: model}, Mode.DIGITAL, PERIOD)
    lqt, regulator = pricing.pair(model.name, model.name), pricing.regulator(model.name)
    delay = 0.03
    policy = LiveController(model, command_delay=delay)
    rng = np.random.default_rng(4)
    sent = {0.0: rng.normal(size=3), 0.02: rng.normal(size=3), 0.04: rng.normal(size=3)}
    for t, u in sent.items():
        policy.sent(t, u)
    x0, y0 = rng.normal(size=6), rng.normal(size=6)
    goal = np.array([1.0, 2, 3, 0, 0, 0])
    stamp, tick = 0.01, 0.06
    acts = tick + delay
    # Held: zero until 0.03, then each sent command from its tick + delay.
    edges = [stamp, 0.03, 0.05, 0.07, acts]
    held = [np.zeros(3), *sent.values()]
    x = x0.copy()
    for (begin, end), u in zip(zip(edges[:-1], edges[1:]), held):
        tau = end - begin
        x = np.concatenate([x[:3] + x[3:] * tau + 0.5 * u * tau ** 2, x[3:] + u * tau])
    y = goal + regulator.transition(acts - stamp) @ (y0 - goal)
    expected = lqt.control(x[None], y[None], goal[None])[0]
    got = policy.command(tick, lqt, regulator, (stamp, x0), (stamp, y0), goal)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    # No compensation: the states at the tick itself.
    plain = LiveController(model)
    x_tick = x0[:3] + x0[3:] * (tick - stamp), x0[3:]
    np.testing.assert_allclose(
        plain.command(tick, lqt, regulator, (stamp, x0), (stamp, y0), goal),
        lqt.control(np.concatenate(x_tick)[None],
                    (goal + regulator.transition(tick - stamp) @ (y0 - goal))[None],
                    goal[None])[0], rtol=1e-9)
    with pytest.raises(ValueError, match='command_delay'):
        LiveController(model, command_delay=-0.01)


def test_shared_exponentials_are_the_exact_ones_computed_once_per_interval():
    """Controllers ticking together on states of one stamp reuse each interval's exponentials.

    The memo returns what zoh_discretize and the regulator compute (bit for bit), so a
    controller sharing it commands exactly as one that does not; it keeps ``size`` entries.
    """
    model = get_model('double_integrator')
    pricing = Pricing({model.name: model}, Mode.DIGITAL, PERIOD)
    lqt, regulator = pricing.pair(model.name, model.name), pricing.regulator(model.name)
    shared = Exponentials()
    computed = []
    original = shared._get

    def counting(kind, obj, tau, compute):
        return original(kind, obj, tau, lambda o, h: computed.append((kind, h)) or compute(o, h))
    shared._get = counting
    rng = np.random.default_rng(9)
    alone = [LiveController(model, 0.03) for _ in range(5)]
    together = [LiveController(model, 0.03, exponentials=shared) for _ in range(5)]
    goal = np.array([1.0, 2, 3, 0, 0, 0])
    for k in range(4):
        tick, stamp = 0.1 + k * PERIOD, 0.09 + k * PERIOD   # one stamp for every entity
        for a, b in zip(alone, together):
            own, target = (stamp, rng.normal(size=6)), (stamp, rng.normal(size=6))
            u = a.command(tick, lqt, regulator, own, target, goal)
            np.testing.assert_array_equal(b.command(tick, lqt, regulator, own, target, goal), u)
            a.sent(tick, u)
            b.sent(tick, u)
    # Per tick at most: the own state's two intervals and the target's one, for all five.
    assert 0 < len(computed) <= 3 * 4, computed
    Phi, Gamma = shared.zoh(model, 0.0123)
    expected = zoh_discretize(model, 0.0123)
    np.testing.assert_array_equal(Phi, expected[0])
    np.testing.assert_array_equal(Gamma, expected[1])
    np.testing.assert_array_equal(shared.transition(regulator, -0.02),
                                  regulator.transition(-0.02))
    small = Exponentials(size=2)
    for tau in (0.1, 0.2, 0.3):
        small.zoh(model, tau)
    assert len(small._memo) == 2


def test_propagate_target_follows_its_regulator():
    model = get_model('double_integrator')
    regulator = Pricing({model.name: model}, Mode.DIGITAL, PERIOD).regulator(model.name)
    y0, goal = np.array([1.0, -2, 3, 0.5, 0, -1]), np.array([4.0, 0, -1, 0, 0, 0])
    oracle = _ivp(lambda t, y: regulator.A_cl @ (y - goal), y0, 0.0, 0.37)
    np.testing.assert_allclose(propagate_target(regulator, y0, goal, 0.0, 0.37), oracle,
                               rtol=1e-8, atol=1e-9)


def test_newest_states_refuse_older_or_equal_stamps():
    states = NewestStates()
    assert states.offer('cf1', 1.0, np.zeros(6))
    assert not states.offer('cf1', 1.0, np.ones(6))
    assert not states.offer('cf1', 0.5, np.ones(6))
    assert states.offer('cf1', 1.25, np.ones(6)) and states.newest('cf1')[0] == 1.25
    assert states.age('cf1', 2.0) == 0.75 and states.age('t1', 2.0) == math.inf


def test_command_history_holds_and_forgets():
    history = CommandHistory(np.zeros(1), keep=1.0)
    for t in np.arange(0.0, 3.0, 0.5):
        history.hold(t, np.array([t]))
    history.hold(1.0, np.array([-1.0]))              # older than the newest: ignored
    assert history.at(-1.0)[0] in (0.0, 1.0)         # before what is kept
    assert history.at(2.7)[0] == 2.5 and history.at(2.0)[0] == 2.0
    assert history.times[0] >= 1.0                   # 1 s behind the newest, and one more


def test_live_roster_events_and_first_plan():
    roster = LiveRoster(2, 2, timeout=1.0, plan_deadline=5.0, start=0.0)
    roster.heard('agent', 0, 0.1)
    roster.heard('target', 0, 0.2)
    events = roster.update(0.5)
    assert [(e.kind, e.agent, e.target) for e in events] == [
        ('appeared', 0, None), ('appeared', None, 0)]
    assert roster.ready(0.5) == '' and roster.missing('agent') == [1]
    roster.update(5.0)
    assert roster.ready(5.0) == ''                   # silent by now: nobody to plan for
    roster.heard('agent', 0, 4.9)
    roster.heard('target', 0, 4.9)
    roster.update(5.0)
    assert roster.ready(5.0) == 'deadline'
    for kind in ('agent', 'target'):
        for k in (0, 1):
            roster.heard(kind, k, 5.5)
    roster.update(5.6)
    assert roster.ready(5.6) == 'all'
    roster.heard('agent', 0, 7.0)
    roster.heard('target', 0, 7.0)
    roster.heard('target', 1, 7.0)
    lost = roster.update(7.0)                        # agent 1 silent since 5.5
    assert [(e.kind, e.agent) for e in lost] == [('lost', 1)]
    roster.heard('agent', 1, 7.1)
    assert [(e.kind, e.agent) for e in roster.update(7.2)] == [('appeared', 1)]
    with pytest.raises(ValueError, match='agent_timeout'):
        LiveRoster(1, 1, timeout=0.0, plan_deadline=1.0, start=0.0)


def test_live_roster_first_plan_waits_for_every_active_agents_controller():
    roster = LiveRoster(3, 1, timeout=1.0, plan_deadline=5.0, start=0.0)
    for kind, k in (('agent', 0), ('agent', 1), ('agent', 2), ('target', 0)):
        roster.heard(kind, k, 0.5)
    roster.update(1.0)
    assert roster.ready(1.0) == 'all'
    assert roster.first_plan(1.0, commanded=set()) == ''
    assert roster.first_plan(1.0, commanded={0, 2}) == ''          # agent 1's still starting
    assert roster.first_plan(1.0, commanded={0, 1, 2}) == 'all'
    assert roster.first_plan(1.0, commanded=[2, 1, 0, 7]) == 'all'  # any container of indices
    # Only the active agents' controllers count: one silent agent's does not hold it back ...
    for kind, k in (('agent', 0), ('agent', 1), ('target', 0)):
        roster.heard(kind, k, 2.0)
    roster.update(2.0)
    assert roster.active('agent') == [0, 1] and roster.ready(2.0) == ''
    assert roster.first_plan(2.0, commanded={0, 1}) == ''           # ... but it is not heard
    # At plan_deadline it plans over those heard, commanded or not.
    for kind, k in (('agent', 0), ('agent', 1), ('target', 0)):
        roster.heard(kind, k, 5.0)
    roster.update(5.0)
    assert roster.first_plan(5.0, commanded=set()) == 'deadline'
    roster.heard('agent', 2, 5.0)
    roster.update(5.0)
    assert roster.first_plan(4.99, commanded=set()) == ''
    assert roster.first_plan(5.0, commanded=set()) == 'all'


def test_live_roster_loses_no_one_at_the_look_that_ends_its_own_stall():
    roster = LiveRoster(2, 1, timeout=1.0, plan_deadline=5.0, start=0.0, max_check_gap=0.25)
    for k in (0, 1):
        roster.heard('agent', k, 0.1)
    roster.heard('target', 0, 0.1)
    assert len(roster.update(0.2, wall=100.0)) == 3
    # The node did not run for 3 s: its first look after that judges no silence ...
    assert roster.update(3.2, wall=103.0) == []
    # ... and the states that waited queued meanwhile come in before the next look.
    roster.heard('agent', 0, 3.15)
    roster.heard('target', 0, 3.15)
    lost = roster.update(3.25, wall=103.05)
    assert [(e.kind, e.agent) for e in lost] == [('lost', 1)]
    assert roster.stalls.unobserved == 3.0


def test_live_reason_replans_at_live_events_only():
    from dot_assign_ros.core.planning import Plan
    active, lost, pending = 'active', 'lost', 'pending'
    plan = Plan(policy='dyn', time=1.0, agents=[0, 1], targets=[0], assignment={0: 0, 1: 0},
                unassigned_targets=[], predicted_cost=1.0, pair_costs={}, cost_matrix_time=0,
                solve_time=0)
    dyn, emd = ReplanSchedule('dyn', 5), ReplanSchedule('emd', 5)
    assert dyn.live_reason(1.0, PERIOD, None, [active], [active]) == 'start'
    assert dyn.live_reason(9.0, PERIOD, plan, [active, active], [active, pending]) == ''
    assert dyn.live_reason(9.0, PERIOD, plan, [active, lost], [active, pending]) == 'event'
    assert dyn.live_reason(9.0, PERIOD, plan, [active, active], [active, active]) == 'event'
    assert dyn.live_reason(9.0, PERIOD, plan, [active, active, active],
                           [active, pending]) == 'event'          # a third agent rejoined
    assert emd.live_reason(1.09, PERIOD, plan, [active, active], [active, pending]) == ''
    assert emd.live_reason(1.1, PERIOD, plan, [active, active], [active, pending]) == 'period'


def test_safe_input_holds_the_models_at_rest():
    for name in ('double_integrator', 'quadcopter'):
        model = get_model(name)
        rest = np.zeros(model.state_dim)
        rest[list(model.position_indices)] = [3.0, -1.0, 2.0]    # hovering, level
        assert np.all(model.A @ rest + model.B @ model.safe_input() == 0), name


def test_a_scenario_implies_its_fleet():
    scenario = builtin_scenario('quadcopter', 2, 3)
    fleet = fleet_of(scenario)
    assert fleet.agent_names == ('agent_0', 'agent_1')
    assert [t.state_topic for t in fleet.targets] == ['target_0/state', 'target_1/state',
                                                      'target_2/state']
    assert fleet.agents[1].command_topic == 'agent_1/cmd'
    assert fleet.agents[0].state_type == 'sensor_msgs/msg/JointState'
    np.testing.assert_array_equal(fleet.targets[2].goal, scenario.target_goals[2])
    assert fleet_of(builtin_scenario('double_integrator', 1)).agents[0].state_topic == \
        'agent_0/odom'
    mixed = builtin_scenario('mixed', 4, seed=1)
    fleet = fleet_of(mixed)
    for member, row in zip(fleet.targets, mixed.target_goals):
        d = mixed.models[member.model].state_dim
        np.testing.assert_array_equal(member.goal, row[:d])     # not the padded row


def test_fleet_file_round_trip(tmp_path):
    goals = {'t1': np.array([1.0, 2, 3, 0, 0, 0]), 't2': np.array([0.0, 0, 1, 0, 0, 0])}
    fleet = load_fleet(_fleet_file(tmp_path, ['cf1', 'uav_12'], goals))
    assert fleet.agent_names == ('cf1', 'uav_12') and fleet.control_period == PERIOD
    assert fleet.models[MODEL.name].Q[0, 0] == 4.0
    assert fleet.agents[1].state_topic == 'uav_12/odom'
    assert fleet.agents[1].state_type == 'nav_msgs/msg/Odometry'
    np.testing.assert_array_equal(fleet.targets[0].goal, goals['t1'])
    latched = load_fleet(_fleet_file(tmp_path, ['cf1'], goals, goals_in_file=False))
    assert latched.targets[1].goal is None and latched.targets[1].goal_topic == 't2/goal'


@pytest.mark.parametrize('change, message', [
    (lambda f: f['agents'][0].update(name='cf-1'), "agents[0].name = 'cf-1'"),
    (lambda f: f['agents'][0].update(name='t1'), "targets[0].name = 't1' is taken by agents[0]"),
    (lambda f: f['agents'][0].update(model='glider'), "agents[0].model = 'glider'"),
    (lambda f: f['agents'][0].update(state_topic='cf1//odom'), 'agents[0].state_topic'),
    (lambda f: f['agents'][0].update(state_type='std_msgs/String'), 'agents[0].state_type'),
    (lambda f: f['agents'][0].update(speed=3), "agents[0] has unknown fields ['speed']"),
    (lambda f: f['targets'][0].update(goal=[1, 0, 0, 1, 0, 0]), 'targets[0].goal'),
    (lambda f: f['targets'][0].update(goal=['x']), 'targets[0].goal'),
    (lambda f: f.update(control_period=-0.02), 'control_period must be'),
    (lambda f: f.update(replan_period=0.03), 'replan_period = 0.03'),
    (lambda f: f.update(agents=[]), 'agents must be a non-empty list'),
    (lambda f: f.update(models={'m': {'base': 'quadcopter', 'state_names': list('abcdefghijkl')}})
     or f['agents'][0].update(model='m', state_type='nav_msgs/msg/Odometry'),
     'cannot hold the state'),
])
def test_bad_fleet_files_name_the_field_and_value(tmp_path, change, message):
    data = {'name': 'lab', 'control_period': 0.02,
            'agents': [{'name': 'cf1', 'model': 'double_integrator'}],
            'targets': [{'name': 't1', 'model': 'double_integrator',
                         'goal': [0, 0, 1, 0, 0, 0]}]}
    change(data)
    path = tmp_path / 'fleet.yaml'
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(FleetError) as err:
        load_fleet(path)
    assert message in str(err.value), str(err.value)


def test_a_fleet_may_mix_models_of_different_dimensions(tmp_path):
    """A quadcopter (12 states, Odometry on the principal branch) tracking a DI target."""
    data = {'name': 'lab', 'control_period': 0.01, 'models': {'q': 'quadcopter'},
            'agents': [{'name': 'cf1', 'model': 'q', 'state_type': 'nav_msgs/Odometry'}],
            'targets': [{'name': 't1', 'model': 'double_integrator',
                         'goal': [0, 0, 1, 0, 0, 0]}]}
    path = tmp_path / 'fleet.yaml'
    path.write_text(yaml.safe_dump(data))
    fleet = load_fleet(path)
    assert [fleet.models[m].state_dim for m in (*fleet.agent_models, *fleet.target_models)] \
        == [12, 6]


def test_hostile_fleet_files_are_refused(tmp_path):
    path = tmp_path / 'fleet.yaml'
    path.write_text('a: &x [1, 2]\nagents: *x\ntargets: *x\n')
    with pytest.raises(FleetError, match='aliases are not allowed'):
        load_fleet(path)
    path.write_bytes(b'\xff\xfe')
    with pytest.raises(FleetError, match='not UTF-8'):
        load_fleet(path)
    with pytest.raises(FleetError, match='cannot read'):
        load_fleet(tmp_path / 'missing.yaml')


def test_a_planner_started_mid_run_waits_for_the_plan_in_force_until_its_timeout():
    schedule, plan = ReplanSchedule('dyn', 5), object()
    assert schedule.awaits_recovery(3, None, waited=0.5, recovery_timeout=2.0)
    assert not schedule.awaits_recovery(3, None, waited=2.0, recovery_timeout=2.0)   # gave up
    assert not schedule.awaits_recovery(0, None, waited=0.0, recovery_timeout=2.0)   # at start
    assert not schedule.awaits_recovery(3, plan, waited=0.0, recovery_timeout=2.0)   # recovered
