# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Built-in scenarios: the paper's two experiments, a mixed swarm and a lab arena, seeded.

:func:`builtin_scenario` sizes and seeds one by its name (:data:`BUILTIN_SCENARIOS`: the names
the nodes' ``scenario`` parameter and ``--model`` accept); :func:`paper_swarm` stacks them for
planning swarms beyond what the graph runs.
"""

from __future__ import annotations

import numpy as np

from .lqt import recommended_control_period
from .models import get_model
from .scenario_data import Scenario
from .scenario_limits import MAX_ENTITIES, MAX_PLAN_ENTITIES, ScenarioError

__all__ = ['paper_double_integrator', 'paper_quadcopter', 'mixed_swarm', 'lab_arena',
           'LAB_ARENA', 'spread_points', 'BUILTIN_SCENARIOS', 'builtin_scenario', 'paper_swarm']


def _sample(rng, low_high, shape):
    low, high = low_high
    return rng.uniform(low, high, shape)


def paper_double_integrator(num_agents: int = 5, num_targets: int | None = None,
                            seed: int = 0, **overrides) -> Scenario:
    """The paper's double-integrator experiment (section "Double integrators").

    Positions U(−1000, 1000) m, agent velocities U(−5000, 5000) m/s, target
    velocities U(−1000, 1000) m/s, goals at U(−1000, 1000) m with zero velocity.
    """
    m = num_agents if num_targets is None else num_targets
    rng = np.random.default_rng(seed)
    agents = np.hstack([_sample(rng, (-1000, 1000), (num_agents, 3)),
                        _sample(rng, (-5000, 5000), (num_agents, 3))])
    targets = np.hstack([_sample(rng, (-1000, 1000), (m, 3)),
                         _sample(rng, (-1000, 1000), (m, 3))])
    goals = np.hstack([_sample(rng, (-1000, 1000), (m, 3)), np.zeros((m, 3))])
    model = get_model('double_integrator')
    fields = dict(name=f'paper_di_{num_agents}v{m}', models={model.name: model},
                  agent_models=[model.name] * num_agents, target_models=[model.name] * m,
                  agent_states=agents, target_states=targets, target_goals=goals,
                  duration=5.0, control_period=recommended_control_period(model), seed=seed)
    fields.update(overrides)
    return Scenario(**fields)


def paper_quadcopter(num_agents: int = 5, num_targets: int | None = None,
                     seed: int = 0, **overrides) -> Scenario:
    """The paper's linearized-quadcopter experiment.

    Positions U(−100, 100) m, agent velocities U(−500, 500) m/s, target
    velocities U(−50, 50) m/s, attitudes U(−2π, 2π) rad, body rates U(−25, 25)
    rad/s, goals at U(−100, 100) m at rest, level.
    """
    m = num_agents if num_targets is None else num_targets
    rng = np.random.default_rng(seed)

    def draw(count, speed):
        return np.hstack([_sample(rng, (-100, 100), (count, 3)),
                          _sample(rng, (-2 * np.pi, 2 * np.pi), (count, 3)),
                          _sample(rng, (-speed, speed), (count, 3)),
                          _sample(rng, (-25, 25), (count, 3))])

    agents = draw(num_agents, 500)
    targets = draw(m, 50)
    goals = np.hstack([_sample(rng, (-100, 100), (m, 3)), np.zeros((m, 9))])
    model = get_model('quadcopter')
    fields = dict(name=f'paper_quad_{num_agents}v{m}', models={model.name: model},
                  agent_models=[model.name] * num_agents, target_models=[model.name] * m,
                  agent_states=agents, target_states=targets, target_goals=goals,
                  duration=5.0, control_period=recommended_control_period(model), seed=seed)
    fields.update(overrides)
    return Scenario(**fields)


def mixed_swarm(num_agents: int = 6, num_targets: int | None = None, seed: int = 0,
                **overrides) -> Scenario:
    """A mixed swarm: quadcopters and double integrators on both sides, in one arena.

    The first ⌈n/2⌉ agents and ⌈m/2⌉ targets are linearized quadcopters, the others
    double integrators. Every entity is drawn from the paper's quadcopter ranges
    (the smaller arena of the two experiments): positions U(−100, 100) m, agent
    velocities U(−500, 500) m/s, target velocities U(−50, 50) m/s; quadcopters also
    attitudes U(−2π, 2π) rad and body rates U(−25, 25) rad/s; goals at U(−100, 100) m
    at rest (level, hovering). Control period: the quadcopter's 0.01 s (the faster
    of the two recommended rates). States are padded rows (see :class:`~.scenario_data.Scenario`).
    """
    m = num_agents if num_targets is None else num_targets
    rng = np.random.default_rng(seed)
    quad, di = get_model('quadcopter'), get_model('double_integrator')

    def draw(count, speed):
        quads, dis = -(-count // 2), count // 2
        rows = np.zeros((count, quad.state_dim))
        rows[:quads] = np.hstack([_sample(rng, (-100, 100), (quads, 3)),
                                  _sample(rng, (-2 * np.pi, 2 * np.pi), (quads, 3)),
                                  _sample(rng, (-speed, speed), (quads, 3)),
                                  _sample(rng, (-25, 25), (quads, 3))])
        rows[quads:, :di.state_dim] = np.hstack([_sample(rng, (-100, 100), (dis, 3)),
                                                 _sample(rng, (-speed, speed), (dis, 3))])
        return rows, [quad.name] * quads + [di.name] * dis

    agents, agent_models = draw(num_agents, 500)
    targets, target_models = draw(m, 50)
    goals = np.zeros((m, quad.state_dim))
    goals[:, :3] = _sample(rng, (-100, 100), (m, 3))
    fields = dict(name=f'mixed_{num_agents}v{m}', models={quad.name: quad, di.name: di},
                  agent_models=agent_models, target_models=target_models,
                  agent_states=agents, target_states=targets, target_goals=goals,
                  duration=5.0, control_period=min(recommended_control_period(quad),
                                                   recommended_control_period(di)),
                  seed=seed)
    fields.update(overrides)
    return Scenario(**fields)


def spread_points(rng, count: int, low, high, min_gap: float, tries: int = 2000) -> np.ndarray:
    """``count`` points (count, 3) uniform in the box [low, high] (m), each ≥ ``min_gap`` apart.

    Drawn one at a time, a draw closer than ``min_gap`` to those kept is drawn again;
    ScenarioError if ``tries`` draws in a row fail (the box is too full).
    """
    low, high = np.asarray(low, dtype=float), np.asarray(high, dtype=float)
    points = np.zeros((count, 3))
    for k in range(count):
        for _ in range(tries):
            point = rng.uniform(low, high)
            if k == 0 or np.min(np.linalg.norm(points[:k] - point, axis=1)) >= min_gap:
                points[k] = point
                break
        else:
            raise ScenarioError(f'cannot place {count} points {min_gap} m apart in the box '
                                f'{low.tolist()}..{high.tolist()} m (placed {k})')
    return points


#: The lab arena (m): a Crazyflie-sized flight room.
LAB_ARENA = (4.0, 4.0, 2.0)


def lab_arena(num_agents: int = 10, num_targets: int | None = None, seed: int = 0,
              arena=LAB_ARENA, start_gap: float = 0.5, goal_gap: float = 0.8,
              **overrides) -> Scenario:
    """Double integrators at rest in a lab arena tracking targets that fly to their goals.

    Agents and targets start at rest, uniform in the box [0, arena] (m); agents' starts are
    each ≥ ``start_gap`` apart, the targets' goals ≥ ``goal_gap`` apart, so every agent can
    sit on its target with a safety radius below ``goal_gap`` kept. 4 s at 50 Hz, no
    capture.
    """
    m = num_agents if num_targets is None else num_targets
    rng = np.random.default_rng(seed)
    starts = spread_points(rng, num_agents, np.zeros(3), arena, start_gap)
    goals = spread_points(rng, m, np.zeros(3), arena, goal_gap)
    target_starts = rng.uniform(np.zeros(3), arena, (m, 3))
    model = get_model('double_integrator')
    goal_states = np.hstack([goals, np.zeros((m, 3))])
    fields = dict(name=f'lab_di_{num_agents}v{m}', models={model.name: model},
                  agent_models=[model.name] * num_agents, target_models=[model.name] * m,
                  agent_states=np.hstack([starts, np.zeros((num_agents, 3))]),
                  target_states=np.hstack([target_starts, np.zeros((m, 3))]),
                  target_goals=goal_states,
                  duration=4.0, control_period=recommended_control_period(model), seed=seed)
    fields.update(overrides)
    return Scenario(**fields)


BUILTIN_SCENARIOS = {
    'double_integrator': paper_double_integrator,
    'quadcopter': paper_quadcopter,
    'mixed': mixed_swarm,
    'lab': lab_arena,
}


def builtin_scenario(model: str = 'double_integrator', agents: int = 5,
                     targets: int | None = None, seed: int = 0, **overrides) -> Scenario:
    """The paper's experiment for a built-in model name, sized and seeded."""
    try:
        factory = BUILTIN_SCENARIOS[model]
    except KeyError:
        raise ScenarioError(f'model = {model!r} has no built-in scenario; choose one of '
                            f'{sorted(BUILTIN_SCENARIOS)}') from None
    if isinstance(agents, bool) or not isinstance(agents, int) or agents < 1:
        raise ScenarioError(f'agents must be a whole number ≥ 1, got {agents!r}')
    if targets is not None and (isinstance(targets, bool) or not isinstance(targets, int)
                                or targets < 1):
        raise ScenarioError(f'targets must be a whole number ≥ 1, got {targets!r}')
    if agents + (targets or agents) > MAX_ENTITIES:
        raise ScenarioError(f'agents = {agents} with targets = {targets or agents} exceed '
                            f'the limit of {MAX_ENTITIES} entities')
    return factory(agents, targets, seed, **overrides)


def paper_swarm(model: str, agents: int, targets: int | None = None, seed: int = 0):
    """The paper's states for a swarm of any size, for planning without the graph.

    Stacks built-in scenarios of ≤ 1000 agents (seeds seed, seed + 1, …), so
    sizes beyond :data:`MAX_ENTITIES` (which bounds what the node graph runs), up to
    :data:`MAX_PLAN_ENTITIES`, follow the same distributions. Returns a dict with ``models``,
    ``agent_models``, ``agent_states`` (n, d), ``target_models``,
    ``target_states`` (m, d), ``goals`` (m, d) and ``control_period``.
    """
    targets = agents if targets is None else targets
    for name, value in (('agents', agents), ('targets', targets)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ScenarioError(f'{name} must be a whole number ≥ 1, got {value!r}')
    if agents + targets > MAX_PLAN_ENTITIES:
        raise ScenarioError(f'agents = {agents} with targets = {targets} exceed the plan limit '
                            f'of {MAX_PLAN_ENTITIES} entities (agents + targets)')
    chunks = -(-max(agents, targets) // 1000)

    def split(total):
        return [total * (k + 1) // chunks - total * k // chunks for k in range(chunks)]

    sizes = list(zip(split(agents), split(targets)))
    parts = [builtin_scenario(model, max(n, 1), max(m, 1), seed + k)
             for k, (n, m) in enumerate(sizes)]
    first = parts[0]
    return dict(models=first.models,
                agent_models=[name for p, (n, _) in zip(parts, sizes)
                              for name in p.agent_models[:n]],
                agent_states=np.vstack([p.agent_states[:n] for p, (n, _) in zip(parts, sizes)]),
                target_models=[name for p, (_, m) in zip(parts, sizes)
                               for name in p.target_models[:m]],
                target_states=np.vstack([p.target_states[:m]
                                         for p, (_, m) in zip(parts, sizes)]),
                goals=np.vstack([p.target_goals[:m] for p, (_, m) in zip(parts, sizes)]),
                control_period=first.control_period)
