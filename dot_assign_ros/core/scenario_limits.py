# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""How many entities a scenario may hold, and the error that names what is wrong with one.

Every scenario module refuses bad input with :class:`ScenarioError` (the fields' checks in
:mod:`.scenario_data`, the readers :mod:`.scenario_yaml` and :mod:`.scenario_npz`, the
generators in :mod:`.scenario_builtins`; the fleet file's reader too), so it lives below
them all. Each reader keeps its own byte limits.
"""

__all__ = ['ScenarioError', 'MAX_ENTITIES', 'MAX_PLAN_ENTITIES']

#: Largest swarm a scenario may hold (agents + targets); the graph runs one
#: controller node per agent, so this bounds processes' memory and discovery.
#: Kept at what the graph was measured to carry (docs/BENCHMARKS.md, "Limits of the graph"):
#: ``dot-assign run --agents 1000 --duration 1`` (2000 entities, lockstep) completed
#: but took 17 min of wall time at load 14-22, stepped at 0.43 steps/s and dropped
#: 150 messages; more would not be honest.
MAX_ENTITIES = 2000

#: Largest swarm planned without the graph (agents + targets: ``dot-assign plan
#: --model M --agents N``, :func:`~.scenario_builtins.paper_swarm`): the certified sparse
#: solver's measured range, 10⁵ agents onto 10⁵ targets.
MAX_PLAN_ENTITIES = 200_000


class ScenarioError(ValueError):
    """A scenario field is missing, malformed or inconsistent (the message names it)."""
