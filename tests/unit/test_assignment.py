# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Assignment against brute force, both backends, and its refusals."""

from functools import lru_cache
import itertools
import warnings

from dot_assign_ros.core.assignment import (AssignmentError, BACKENDS, distance_cost_matrix,
                                            solve_assignment)
from dot_assign_ros.core.models import get_model, model_from_dict
from dot_assign_ros.core.planning import Pricing
import numpy as np
import pytest

SIZES = [(n, m) for n in range(1, 8) for m in range(1, 8)]


@lru_cache(maxsize=None)
def feasible_maps(n, m):
    """Every admissible agent → target map (k, n) for an n × m problem.

    n = m: permutations; n < m: injective maps; n > m: every map onto the
    targets in which each target gets ⌊n/m⌋ or ⌈n/m⌉ agents.
    """
    if n <= m:
        return np.array(list(itertools.permutations(range(m), n)), dtype=np.int64)
    maps = np.array(list(itertools.product(range(m), repeat=n)), dtype=np.int8)
    counts = np.stack([(maps == j).sum(axis=1) for j in range(m)], axis=1)
    keep = (counts >= n // m).all(axis=1) & (counts <= -(-n // m)).all(axis=1)
    return maps[keep].astype(np.int64)


def brute_force(C):
    maps = feasible_maps(*C.shape)
    totals = C[np.arange(C.shape[0]), maps].sum(axis=1)
    return totals.min()


def check_feasible(result, n, m):
    sigma = result.agent_to_target
    assert sigma.shape == (n,)
    assert sigma.min() >= 0 and sigma.max() < m
    counts = np.bincount(sigma, minlength=m)
    if n <= m:
        assert len(np.unique(sigma)) == n
        np.testing.assert_array_equal(np.sort(np.concatenate([sigma, result.unassigned_targets])),
                                      np.arange(m))
    else:
        assert counts.min() >= n // m and counts.max() <= -(-n // m)
        assert len(result.unassigned_targets) == 0


@pytest.mark.parametrize('seed', [0, 1])
@pytest.mark.parametrize('backend', BACKENDS)
@pytest.mark.parametrize('n,m', SIZES)
def test_matches_brute_force(n, m, backend, seed):
    rng = np.random.default_rng(1000 * seed + 10 * n + m)
    C = rng.uniform(0.0, 1e9, (n, m)) * rng.uniform(0.5, 2.0, (n, 1))
    result = solve_assignment(C, backend=backend)
    check_feasible(result, n, m)
    assert result.backend == backend
    assert result.objective == pytest.approx(C[np.arange(n), result.agent_to_target].sum(),
                                             rel=1e-15)
    assert result.objective == pytest.approx(brute_force(C), rel=1e-12)
    assert result.compute_time >= 0


@pytest.mark.parametrize('n,m', [(5, 5), (4, 7), (7, 3), (7, 2), (6, 4)])
def test_integer_costs_with_ties(n, m):
    """Degenerate LPs: POT's vertex is still an admissible 0/1 assignment at the optimum."""
    rng = np.random.default_rng(n + 7 * m)
    for C in (np.zeros((n, m)), rng.integers(0, 3, (n, m)).astype(float)):
        optimum = brute_force(C)
        for backend in BACKENDS:
            result = solve_assignment(C, backend=backend)
            check_feasible(result, n, m)
            assert result.objective == optimum


@pytest.mark.parametrize('n', [2, 10, 40])
def test_backends_agree_and_pot_returns_a_permutation(n):
    rng = np.random.default_rng(n)
    C = rng.uniform(0, 1, (n, n)) ** 3 * 1e8
    pot = solve_assignment(C, backend='pot')
    sp = solve_assignment(C, backend='scipy')
    np.testing.assert_array_equal(np.sort(pot.agent_to_target), np.arange(n))
    assert pot.objective == pytest.approx(sp.objective, rel=1e-12)


def test_negative_costs_and_unbalanced_shapes_with_real_lqt_prices():
    """Heterogeneous dyn prices (order 1e9) through both backends, n > m and n < m."""
    models = {'double_integrator': get_model('double_integrator'),
              'di_heavy': model_from_dict('di_heavy', {'base': 'double_integrator',
                                                       'R': (10 * np.eye(3)).tolist()})}
    pricing = Pricing(models, 'continuous')
    rng = np.random.default_rng(9)
    for n, m in ((7, 3), (3, 6)):
        x = np.hstack([rng.uniform(-1000, 1000, (n, 3)), rng.uniform(-5000, 5000, (n, 3))])
        y = np.hstack([rng.uniform(-1000, 1000, (m, 3)), rng.uniform(-1000, 1000, (m, 3))])
        g = np.hstack([rng.uniform(-1000, 1000, (m, 3)), np.zeros((m, 3))])
        C = pricing.cost_matrix((['double_integrator', 'di_heavy'] * n)[:n], x,
                                (['di_heavy', 'double_integrator'] * m)[:m], y, g)
        C = C - C.mean()                                 # negative entries too
        optimum = brute_force(C)
        for backend in BACKENDS:
            result = solve_assignment(C, backend=backend)
            check_feasible(result, n, m)
            assert result.objective == pytest.approx(optimum, rel=1e-12, abs=1e-3)


@pytest.mark.parametrize('backend', BACKENDS)
@pytest.mark.parametrize('bad', [np.nan, -np.inf])
def test_non_finite_entry_is_named(backend, bad):
    C = np.ones((3, 4))
    C[1, 2] = bad
    with pytest.raises(AssignmentError, match=rf'C\[1, 2\] is {bad}'):
        solve_assignment(C, backend=backend)


@pytest.mark.parametrize('C', [np.ones(4), np.ones((2, 2, 2)), np.ones((0, 3)), np.ones((3, 0)),
                               np.float64(1.0)])
def test_wrong_shape_is_refused(C):
    with pytest.raises(AssignmentError, match='non-empty 2-D array, got shape'):
        solve_assignment(C)


def test_unknown_backend_is_refused():
    with pytest.raises(AssignmentError, match="'gurobi'"):
        solve_assignment(np.ones((2, 2)), backend='gurobi')


def test_pot_stopped_early_raises_instead_of_returning_a_suboptimal_plan():
    rng = np.random.default_rng(0)
    C = rng.uniform(0, 1, (60, 60))
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')                 # POT also warns; the error is the point
        with pytest.raises(AssignmentError, match='did not reach the optimum'):
            solve_assignment(C, backend='pot', num_iter_max=10)
    # With the default cap the same problem solves to the scipy optimum.
    assert solve_assignment(C).objective == pytest.approx(
        solve_assignment(C, backend='scipy').objective, rel=1e-12)


@pytest.mark.parametrize('exponent', [1, 2, 1.0, 2.0])
def test_distance_cost_matrix_against_a_loop(exponent):
    rng = np.random.default_rng(3)
    p = rng.uniform(-1000, 1000, (5, 3))
    q = rng.uniform(-1000, 1000, (4, 3))
    C = distance_cost_matrix(p, q, exponent)
    expected = np.empty((5, 4))
    for i in range(5):
        for j in range(4):
            expected[i, j] = np.sqrt(sum((p[i, k] - q[j, k]) ** 2 for k in range(3))) ** exponent
    np.testing.assert_allclose(C, expected, rtol=1e-12)


@pytest.mark.parametrize('exponent', [0, 3, 1.5, -1])
def test_distance_exponent_must_be_1_or_2(exponent):
    with pytest.raises(AssignmentError, match='emd_exponent must be 1 or 2'):
        distance_cost_matrix(np.zeros((1, 3)), np.zeros((1, 3)), exponent)


def test_identical_point_sets_are_matched_to_themselves():
    rng = np.random.default_rng(2)
    p = rng.uniform(-10, 10, (12, 3))
    order = rng.permutation(12)
    for exponent in (1, 2):
        C = distance_cost_matrix(p, p[order], exponent)
        for backend in BACKENDS:
            result = solve_assignment(C, backend=backend)
            np.testing.assert_array_equal(order[result.agent_to_target], np.arange(12))
            assert result.objective == pytest.approx(0.0, abs=1e-9)
