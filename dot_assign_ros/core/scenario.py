# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Scenarios: who is in the world, how they start, and how the run is set up.

:func:`load_scenario` takes what a user names (a YAML or ``.npz`` path, or a built-in's
name), and every public name of the scenario modules is here too, so
``from dot_assign_ros.core.scenario import builtin_scenario`` is all a user needs. The
modules, from the ground up:

* :mod:`.roster`: the fleet interface a scenario shares with a fleet (:class:`Roster`:
  models, names, counts, the control period) and the entity names;
* :mod:`.scenario_limits`: :class:`ScenarioError` and how many entities a scenario holds;
* :mod:`.scenario_yaml`, :mod:`.scenario_npz`: reading files that may be hostile;
* :mod:`.scenario_data`: the :class:`Scenario` itself, its checks and round trips;
* :mod:`.scenario_builtins`: the paper's experiments and the other built-ins, seeded.
"""

from __future__ import annotations

from pathlib import Path

from .roster import agent_name, Roster, target_name
from .scenario_builtins import (builtin_scenario, BUILTIN_SCENARIOS, LAB_ARENA, lab_arena,
                                mixed_swarm, paper_double_integrator, paper_quadcopter,
                                paper_swarm, spread_points)
from .scenario_data import (Event, EVENT_TYPES, own_states, PlanningScenario, Scenario,
                            stack_padded)
from .scenario_limits import MAX_ENTITIES, MAX_PLAN_ENTITIES, ScenarioError
from .scenario_yaml import MAX_FILE_BYTES, MAX_YAML_DEPTH, read_yaml_file, safe_yaml

__all__ = ['ScenarioError', 'Scenario', 'Event', 'EVENT_TYPES', 'MAX_ENTITIES',
           'MAX_PLAN_ENTITIES', 'MAX_FILE_BYTES', 'MAX_YAML_DEPTH', 'safe_yaml', 'read_yaml_file',
           'paper_double_integrator', 'paper_quadcopter', 'builtin_scenario', 'paper_swarm',
           'BUILTIN_SCENARIOS', 'load_scenario', 'agent_name', 'target_name', 'own_states',
           'mixed_swarm', 'stack_padded', 'PlanningScenario', 'lab_arena', 'LAB_ARENA',
           'spread_points', 'Roster']


def load_scenario(source, planning: bool = False) -> Scenario:
    """A scenario from a YAML or ``.npz`` path, or a built-in model name (5v5, seed 0).

    ``planning``: a :class:`PlanningScenario` (up to MAX_PLAN_ENTITIES) from a file.
    """
    if isinstance(source, Scenario):
        return source
    if str(source) in BUILTIN_SCENARIOS:
        return builtin_scenario(str(source))
    path = Path(source)
    if not path.exists():
        raise ScenarioError(f'scenario {str(source)!r} is neither a file nor a built-in '
                            f'({sorted(BUILTIN_SCENARIOS)})')
    kind = PlanningScenario if planning else Scenario
    return kind.from_npz(path) if path.suffix == '.npz' else kind.from_yaml(path)
