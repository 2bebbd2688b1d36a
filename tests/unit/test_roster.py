# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""One roster (core.roster): a scenario, the fleet it implies and a bag's setup agree."""

from dot_assign_ros.core.fleet import Fleet, fleet_of, Member, ODOMETRY
from dot_assign_ros.core.roster import Roster
from dot_assign_ros.core.scenario import mixed_swarm, paper_double_integrator
from dot_assign_ros.tools.bag_reading import _setup_from_scenario
import pytest
import yaml

INTERFACE = ('name', 'agent_models', 'target_models', 'control_period', 'num_agents',
             'num_targets', 'agent_names', 'target_names')


@pytest.mark.parametrize('make', [lambda: paper_double_integrator(4, 3, seed=1),
                                  lambda: mixed_swarm(3, seed=2)])
def test_a_scenario_its_fleet_and_its_bag_setup_are_one_roster(make):
    scenario = make()
    fleet = scenario.fleet
    setup = _setup_from_scenario(yaml.safe_dump(scenario.to_dict(), sort_keys=False))
    implied = fleet_of(scenario)
    assert type(fleet) is Fleet
    assert [m.state_topic for m in fleet.agents + fleet.targets] == [
        m.state_topic for m in implied.agents + implied.targets]
    for roster in (scenario, fleet, setup):
        assert isinstance(roster, Roster)
        assert {key: getattr(roster, key) for key in INTERFACE} == {
            key: getattr(scenario, key) for key in INTERFACE}, type(roster)
        assert roster.step_of(3 * scenario.control_period) == 3
    assert scenario.agent_names[-1] == f'agent_{scenario.num_agents - 1}'


def test_a_fleet_names_its_own_members():
    fleet = Fleet(name='lab', models={}, control_period=0.02,
                  agents=(Member('cf1', 'double_integrator', 'cf1/odom', ODOMETRY, 'cf1/cmd'),),
                  targets=(Member('t1', 'double_integrator', 't1/odom', ODOMETRY),
                           Member('t2', 'double_integrator', 't2/odom', ODOMETRY)))
    assert (fleet.num_agents, fleet.num_targets) == (1, 2)
    assert fleet.agent_names == ('cf1',) and fleet.target_names == ('t1', 't2')
    assert fleet.step_of(0.1) == 5
