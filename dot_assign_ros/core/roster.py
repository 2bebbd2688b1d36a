# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The fleet interface: who a run tasks, written once.

A :class:`Roster` names a run's agents and targets, their models and its control
period. Three things are rosters:

* a :class:`~.fleet.Fleet`: who the tasking nodes task, with each member's topics;
* a :class:`~.scenario_data.Scenario`: a fleet plus initial states plus scheduled events
  (``Scenario.fleet`` is the fleet it implies, on the simulator's topics);
* the setup a bag's run is read back with (``tools.bag_reading.Setup``).

What needs only who is tasked (the world, the nodes, the bag analysis, the runner) reads
this interface, whichever of them it holds.

A subclass provides ``name``, ``models`` (model name → model), ``agent_models`` and
``target_models`` (a model name per entity) and ``control_period`` (s); the counts,
the names (``agent_<i>``, ``target_<j>`` unless a fleet names its members) and
:meth:`Roster.step_of` are derived here.
"""

from __future__ import annotations

import functools

__all__ = ['Roster', 'agent_name', 'target_name']


def agent_name(index: int) -> str:
    return f'agent_{index}'


def target_name(index: int) -> str:
    return f'target_{index}'


@functools.lru_cache(maxsize=64)
def _names(prefix: str, count: int) -> tuple:
    # Nodes look names up every step for hundreds of entities.
    return tuple(f'{prefix}_{i}' for i in range(count))


class Roster:
    """The agents and targets of a run, by index, and its control period (module docstring)."""

    __slots__ = ()

    @property
    def num_agents(self) -> int:
        return len(self.agent_models)

    @property
    def num_targets(self) -> int:
        return len(self.target_models)

    @property
    def agent_names(self) -> tuple:
        """Each agent's name (index order): ``agent_<i>``."""
        return _names('agent', self.num_agents)

    @property
    def target_names(self) -> tuple:
        """Each target's name (index order): ``target_<j>``."""
        return _names('target', self.num_targets)

    def step_of(self, time: float) -> int:
        """The control step nearest ``time`` (s): round(time / control_period)."""
        return int(round(time / self.control_period))
