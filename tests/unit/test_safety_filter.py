# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The safety filter (core.safety): oracles, the QP against scipy, and runs that keep r."""

import dataclasses
import itertools

from dot_assign_ros.core.models import double_integrator, model_from_dict
from dot_assign_ros.core.safety import (barrier_constraints, BarrierModel, filter_commands,
                                        FilterCounts, FILTERED, Neighbours,
                                        neighbours_of, QP_TOLERANCE, RELAXED, safe_command,
                                        SafetyError, SafetySettings, sound_sensing_radius,
                                        SwarmSteps, UNTOUCHED)
from dot_assign_ros.core.scenario import lab_arena, paper_double_integrator, Scenario
from dot_assign_ros.core.simulator import simulate
import numpy as np
import pytest
from scipy.optimize import linprog, minimize

RADIUS = 0.3
#: How far below r a sampled run may dip: the barrier holds in continuous time, the world
#: holds each command for 20 ms. Measured minimum over the runs here: ≥ r (no dip seen).
DISCRETIZATION_TOLERANCE = 2e-3
PERIOD = 0.02
DI = BarrierModel.of(double_integrator())


def crossing(starts, goals, name):
    """Agents at rest at ``starts``, each tracking a target that flies to its goal.

    Each target starts beside its agent, so the agents fly the crossing the goals draw.
    """
    starts, goals = np.asarray(starts, float), np.asarray(goals, float)
    n = len(starts)
    model = double_integrator()
    offset = np.array([0.0, 0.0, 0.05])
    rest = np.zeros((n, 3))
    return Scenario(name=name, models={model.name: model},
                    agent_models=[model.name] * n, target_models=[model.name] * n,
                    agent_states=np.hstack([starts, rest]),
                    target_states=np.hstack([starts + offset, rest]),
                    target_goals=np.hstack([goals, rest]), duration=4.0,
                    control_period=PERIOD, safety_radius=RADIUS)


HEAD_ON = crossing([[0, 0, 1], [2, 0, 1]], [[2, 0, 1], [0, 0, 1]], 'head_on')
FOUR_WAY = crossing([[-1.5, 0, 1], [1.5, 0, 1], [0, -1.5, 1], [0, 1.5, 1]],
                    [[1.5, 0, 1], [-1.5, 0, 1], [0, 1.5, 1], [0, -1.5, 1]], 'four_way')


@pytest.mark.parametrize('scenario', [HEAD_ON, FOUR_WAY], ids=['head_on', 'four_way'])
def test_crossings_keep_the_radius_with_the_filter_and_not_without(scenario):
    free = simulate(scenario, safety_filter=False)
    assert free.final_assignment == {i: i for i in range(scenario.num_agents)}, \
        'the oracle needs the agents to cross'
    assert free.separation.min_separation < RADIUS / 2
    assert free.separation.violations >= 1
    safe = simulate(scenario)
    assert safe.safety_filter and safe.filtered_commands > 0
    assert safe.separation.min_separation >= RADIUS - DISCRETIZATION_TOLERANCE
    assert safe.separation.violations == 0
    # The exact cost of the filtered input, more than the nominal run's.
    assert safe.total_cost > free.total_cost


def test_runs_that_never_come_close_are_bit_identical():
    """The paper's arena (hundreds of metres apart): the filter never acts."""
    scenario = paper_double_integrator(6, seed=2, duration=1.0, safety_radius=RADIUS)
    safe, free = simulate(scenario), simulate(scenario, safety_filter=False)
    assert safe.safety_filter and not free.safety_filter
    assert safe.filtered_commands == safe.infeasible_commands == 0
    assert safe.total_cost == free.total_cost
    assert np.array_equal(safe.agent_trajectories, free.agent_trajectories)
    assert np.array_equal(safe.cumulative_cost, free.cumulative_cost)


def random_neighbourhood(rng, k):
    """An agent at the origin with k neighbours near r, closing in."""
    own = np.concatenate([np.zeros(3), rng.normal(0, 1.5, 3)])
    directions = rng.normal(size=(k, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    positions = directions * rng.uniform(RADIUS * 1.02, 0.9, (k, 1))
    velocities = -directions * rng.uniform(0, 3, (k, 1)) + rng.normal(0, 0.5, (k, 3))
    return own, Neighbours(positions, velocities, np.zeros((k, 3)))


def check_against_scipy(model, own, nominal, neighbours, settings, result):
    """The filter's answer against scipy: feasible and minimal, or truly infeasible."""
    p, v, a = (x[0] for x in model.kinematics(own[None]))
    rows, bounds = barrier_constraints(p - neighbours.positions, v - neighbours.velocities,
                                       a - neighbours.drifts, model.M, settings)
    limits = [(-lim, lim) if np.isfinite(lim) else (None, None) for lim in model.limits]
    if result.status == UNTOUCHED:
        applied = np.clip(nominal, -model.limits, model.limits)
        assert np.all(rows @ applied >= bounds)
        assert result.command is nominal or np.array_equal(result.command, nominal)
        return
    feasible = linprog(np.zeros(3), A_ub=-rows, b_ub=-bounds, bounds=limits, method='highs')
    if result.status == RELAXED:
        assert feasible.status == 2, 'relaxed only when the QP is infeasible'
        check_least_violation(result.command, rows, bounds, model.limits, limits)
        return
    assert result.status == FILTERED and feasible.status == 0
    u = result.command
    scale = np.maximum(1.0, np.abs(bounds))
    assert np.all(rows @ u - bounds >= -QP_TOLERANCE * scale)
    assert np.all(np.abs(u) <= model.limits + QP_TOLERANCE)
    best = projection_by_active_sets(nominal, rows, bounds, model.limits)
    assert np.sum((u - nominal) ** 2) <= best * (1 + 1e-9) + 1e-9


def check_least_violation(u, rows, bounds, model_limits, limits):
    """u within the limits, its squared violation minimal (against L-BFGS-B on the hinge)."""
    assert np.all(np.abs(u) <= model_limits + QP_TOLERANCE)

    def violation(w):
        gap = np.maximum(0.0, bounds - rows @ w)
        return float(gap @ gap), -2.0 * rows.T @ gap
    reference = minimize(violation, np.zeros(3), jac=True, method='L-BFGS-B', bounds=limits,
                         options={'ftol': 1e-15, 'gtol': 1e-12, 'maxiter': 2000})
    assert violation(u)[0] <= reference.fun * (1 + 1e-6) + 1e-9


def projection_by_active_sets(u0, rows, bounds, limits):
    """min ‖u − u0‖² over {rows u ≥ bounds, |u| ≤ limits} by brute force over active sets.

    In 3-D the optimum makes at most 3 independent constraints active; each candidate is
    the projection onto their equality set, kept if it satisfies all constraints.
    """
    finite = np.flatnonzero(np.isfinite(limits))
    G = np.vstack([rows, np.eye(3)[finite], -np.eye(3)[finite]])
    b = np.concatenate([bounds, -limits[finite], -limits[finite]])
    scale = np.maximum(1.0, np.abs(b))
    best = np.inf
    for size in range(4):
        for subset in itertools.combinations(range(len(G)), size):
            Gs, bs = G[list(subset)], b[list(subset)]
            if size and np.linalg.matrix_rank(Gs) < size:
                continue
            u = u0 if not size else u0 + Gs.T @ np.linalg.solve(Gs @ Gs.T, bs - Gs @ u0)
            if np.all(G @ u - b >= -1e-9 * scale):
                best = min(best, float(np.sum((u - u0) ** 2)))
    return best


@pytest.mark.parametrize('limited', [False, True], ids=['unlimited', 'input_limits'])
def test_the_qp_solution_satisfies_every_constraint_and_is_minimal(limited):
    model = DI
    if limited:
        model = BarrierModel.of(model_from_dict('double_integrator', {
            'base': 'double_integrator', 'input_limits': [6.0, 6.0, 6.0]}))
    settings = SafetySettings(RADIUS)
    rng = np.random.default_rng(11)
    seen = set()
    for _ in range(150):
        own, neighbours = random_neighbourhood(rng, int(rng.integers(1, 6)))
        nominal = rng.normal(0, 8, 3)
        result = safe_command(model, own, nominal, neighbours, settings)
        check_against_scipy(model, own, nominal, neighbours, settings, result)
        seen.add(result.status)
    assert FILTERED in seen and UNTOUCHED in seen
    if limited:
        assert RELAXED in seen


def test_a_squeezed_agent_flies_the_least_violation():
    """Two neighbours closing from both sides along x, limits 1 m/s²: no command keeps both."""
    model = BarrierModel.of(model_from_dict('double_integrator', {
        'base': 'double_integrator', 'input_limits': [1.0, 1.0, 1.0]}))
    own = np.array([0.0, 0, 0, 0.5, 0, 0])
    neighbours = Neighbours(np.array([[0.32, 0, 0], [-0.32, 0, 0]]),
                            np.array([[-2.0, 0, 0], [2.0, 0, 0]]), np.zeros((2, 3)))
    result = safe_command(model, own, np.zeros(3), neighbours, SafetySettings(RADIUS))
    assert result.status == RELAXED
    check_against_scipy(model, own, np.zeros(3), neighbours, SafetySettings(RADIUS), result)


def test_the_swarm_filter_is_the_per_agent_filter_of_each_agent():
    """One function per agent (split responsibility) gives the swarm's result."""
    rng = np.random.default_rng(5)
    n = 30
    states = np.hstack([rng.uniform(0, [3, 3, 1.5], (n, 3)), rng.normal(0, 1.5, (n, 3))])
    nominal = rng.normal(0, 6, (n, 3))
    settings = SafetySettings(RADIUS)
    active = [i for i in range(n) if i != 4]
    swarm = filter_commands([DI] * n, states, nominal, active, settings)
    assert swarm.filtered > 0
    assert swarm.statuses[4] == UNTOUCHED and np.array_equal(swarm.commands[4], nominal[4])
    for i in active:
        others = [j for j in active if j != i]
        nb = Neighbours(states[others, :3], states[others, 3:], np.zeros((len(others), 3)))
        alone = safe_command(DI, states[i], nominal[i], nb, settings)
        assert alone.status == swarm.statuses[i], i
        assert np.array_equal(alone.command, swarm.commands[i]), i


def test_a_controller_sees_its_row_of_the_swarm_filter_through_swarm_steps():
    """What a lockstep controller holds of step k (SwarmSteps) gives its swarm row, bit for bit.

    States arrive in any order, the active set before or after them; the step is complete
    only with the set and every active state, and a newer set forgets older steps.
    """
    rng = np.random.default_rng(6)
    n = 12
    states = np.hstack([rng.uniform(0, [2, 2, 1], (n, 3)), rng.normal(0, 2, (n, 3))])
    nominal = rng.normal(0, 6, (n, 3))
    settings = SafetySettings(RADIUS)
    active = [i for i in range(n) if i not in (3, 7)]
    swarm = filter_commands([DI] * n, states, nominal, active, settings)
    assert swarm.filtered > 0
    steps = SwarmSteps([DI] * n)
    order = rng.permutation(active)
    assert not steps.put_state(5, int(order[0]), states[order[0]])
    assert not steps.put_active(5, active)                  # states still missing
    assert steps.neighbours(5, int(order[0])) is None
    completed = [steps.put_state(5, int(i), states[i]) for i in order[1:]]
    assert completed == [False] * (len(order) - 2) + [True]
    steps.put_state(5, 3, states[3])                         # an inactive agent's: unused
    counts = FilterCounts()
    for i in active:
        nb = steps.neighbours(5, i)
        assert len(nb.positions) == len(active) - 1
        alone = safe_command(DI, states[i], nominal[i], nb, settings)
        counts.count(alone)
        assert alone.status == swarm.statuses[i], i
        assert np.array_equal(alone.command, swarm.commands[i]), i
    assert counts.as_values() == {'filtered_commands': swarm.filtered,
                                  'infeasible_commands': swarm.infeasible}
    assert not steps.put_active(6, active) and steps.states == {} and 5 not in steps.active
    alone = neighbours_of([DI] * n, {2: states[2]}, 2)
    assert alone.positions.shape == (0, 3)


def test_no_half_beyond_the_sound_sensing_radius_is_violated():
    """Pairs beyond sound_sensing_radius: every half holds, whatever the bounded command."""
    settings = SafetySettings(RADIUS)
    rng = np.random.default_rng(8)
    speed, command = 6.0, 150.0
    reach = sound_sensing_radius(settings, 2 * speed, command)
    assert reach > settings.sensing_radius
    worst = -np.inf
    for _ in range(4000):
        unit = rng.normal(size=(3, 3))
        unit /= np.linalg.norm(unit, axis=1)[:, None]
        dp = unit[0] * reach * rng.uniform(1.0, 1.05)
        dv = (unit[1] - unit[2]) * speed * rng.uniform(0, 1, 1)   # each agent ≤ speed
        row, bound = barrier_constraints(dp[None], dv[None], np.zeros((1, 3)), np.eye(3),
                                         settings)
        u = -command * dp / np.linalg.norm(dp)                   # straight at the other
        worst = max(worst, float(bound[0] - row[0] @ u))
    assert worst <= 0
    # Just inside, the head-on worst case is violated: the radius is not loose by much.
    dp = np.array([reach * 0.97, 0, 0])
    row, bound = barrier_constraints(dp[None], np.array([[-2 * speed, 0, 0]]),
                                     np.zeros((1, 3)), np.eye(3), settings)
    assert bound[0] > row[0] @ np.array([-command, 0, 0])


def test_a_fast_neighbour_beyond_the_sensing_radius_is_still_a_neighbour():
    """Closing at 20 m/s from 1.5 m: past the 1 m sensing radius, inside the sound reach."""
    settings = SafetySettings(RADIUS)
    own = np.array([0.0, 0, 1, 10, 0, 0])
    others = Neighbours(np.array([[1.5, 0, 1]]), np.array([[-10.0, 0, 0]]), np.zeros((1, 3)))
    assert settings.sensing_radius == 1.0
    result = safe_command(DI, own, np.zeros(3), others, settings)
    assert result.status == FILTERED
    rows, bounds = barrier_constraints(np.array([[-1.5, 0, 0]]), np.array([[20.0, 0, 0]]),
                                       np.zeros((1, 3)), np.eye(3), settings)
    assert rows[0] @ result.command >= bounds[0] - QP_TOLERANCE * abs(bounds[0])
    assert rows[0] @ np.zeros(3) < bounds[0]


def test_both_halves_add_up_to_the_pairwise_barrier():
    """Agent i's and agent j's half-constraints sum to 2Δpᵀ(u_i − u_j) ≥ c (DESIGN-NOTES)."""
    settings = SafetySettings(RADIUS, 30.0, 50.0)
    rng = np.random.default_rng(2)
    pi, pj, vi, vj = rng.normal(size=(4, 3))
    row_i, b_i = barrier_constraints((pi - pj)[None], (vi - vj)[None], np.zeros((1, 3)),
                                     np.eye(3), settings)
    row_j, b_j = barrier_constraints((pj - pi)[None], (vj - vi)[None], np.zeros((1, 3)),
                                     np.eye(3), settings)
    dp, dv = pi - pj, vi - vj
    h, h_dot = dp @ dp - RADIUS ** 2, 2 * dp @ dv
    c = -2 * dv @ dv - 80.0 * h_dot - 1500.0 * h
    assert b_i[0] == b_j[0]
    assert b_i[0] + b_j[0] == pytest.approx(c, rel=1e-12)
    assert np.allclose(row_i[0], 2 * dp) and np.allclose(row_j[0], -2 * dp)


@pytest.mark.parametrize('seed', range(12))
def test_dense_lab_arenas_keep_the_radius_with_the_filter(seed):
    """10 double integrators at rest in 4 × 4 × 2 m, starts ≥ 0.5 m, goals ≥ 0.8 m apart."""
    scenario = lab_arena(10, seed=100 + seed, safety_radius=RADIUS)
    safe = simulate(scenario)
    assert safe.separation.min_separation >= RADIUS - DISCRETIZATION_TOLERANCE
    assert safe.separation.violations == 0
    assert safe.infeasible_commands == 0


def test_input_limits_are_respected_and_infeasible_qps_counted():
    """With limits the barrier can ask for more than the model has: counted, never silent."""
    limited = model_from_dict('double_integrator', {'base': 'double_integrator',
                                                    'input_limits': [20.0, 20.0, 20.0]})
    scenario = dataclasses.replace(lab_arena(10, seed=2, safety_radius=RADIUS),
                                   models={'double_integrator': limited})
    safe = simulate(scenario)
    assert safe.filtered_commands > 0 and safe.infeasible_commands > 0
    assert safe.summary().infeasible_commands == safe.infeasible_commands


@pytest.mark.parametrize('fields, words', [
    (dict(radius=0.0), 'safety_radius must be > 0'),
    (dict(radius=-1.0), 'safety_radius must be finite and ≥ 0 (m), got -1.0'),
    (dict(radius=float('nan')), 'safety_radius must be finite and ≥ 0 (m), got nan'),
    (dict(radius=0.3, alpha1=-4.0), 'barrier gain alpha1 must be finite and > 0'),
    (dict(radius=0.3, alpha2=float('inf')), 'barrier gain alpha2 must be finite and > 0'),
    (dict(radius=0.3, sensing_radius=0.2), 'sensing_radius must be > safety_radius'),
])
def test_bad_settings_are_refused_naming_the_field(fields, words):
    with pytest.raises(SafetyError, match=words.replace('(', r'\(').replace(')', r'\)')):
        SafetySettings(**fields)


def test_the_quadcopter_has_no_barrier_model():
    from dot_assign_ros.core.models import linearized_quadcopter
    with pytest.raises(SafetyError, match='relative degree x 4, y 4, z 2'):
        BarrierModel.of(linearized_quadcopter())
