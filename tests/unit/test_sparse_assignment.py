# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The certified sparse assignment solver against scipy, with its certificate rechecked."""

from dot_assign_ros.core import assignment, assignment_problem, assignment_sparse
from dot_assign_ros.core.assignment import (AssignmentError, distance_cost_factors,
                                            distance_cost_matrix, LowRankCost, solve_assignment)
from dot_assign_ros.core.models import get_model, model_from_dict
from dot_assign_ros.core.planning import make_plan, PlanOptions, PlanSide, Pricing
from dot_assign_ros.core.scenario import builtin_scenario
import numpy as np
import pytest


def random_cost(n, m, d=6, seed=0, spread=1e3):
    rng = np.random.default_rng(seed)
    return LowRankCost.single(rng.normal(size=n) * spread, rng.normal(size=m) * spread,
                              rng.normal(size=(n, d)), rng.normal(size=(m, d)) * spread)


def scipy_objective(C):
    return solve_assignment(C, backend='scipy').objective


def check_certificate(result, C):
    """Recompute every reduced cost from the dense matrix: the certificate's claims hold."""
    n, m = C.shape
    cert = result.certificate
    assert result.backend == 'sparse' and cert is not None and cert.certified
    u, v = cert.row_duals, cert.column_duals
    reduced = C - u[:, None] - v[None, :]
    scale = np.abs(C).max()
    assert reduced.min() >= -1e-9 * scale
    assert cert.worst_reduced_cost <= reduced.min() + 1e-9 * scale
    if n < m:
        assert v.max() <= 0.0                       # the dual of 'each target at most once'
    assert cert.dual_objective == pytest.approx(u.sum() + v.sum(), rel=1e-12, abs=1e-9)
    # weak duality: every permutation costs at least the (feasibility-shifted) dual bound
    lower = u.sum() + v.sum() + n * min(0.0, reduced.min())
    assert result.objective >= lower - 1e-9 * max(1.0, abs(result.objective))
    assert result.objective - cert.dual_objective <= cert.gap_bound + 1e-9 * scale
    sigma = result.agent_to_target
    assert len(np.unique(sigma)) == n and sigma.min() >= 0 and sigma.max() < m
    assert result.objective == pytest.approx(C[np.arange(n), sigma].sum(), rel=1e-12)
    np.testing.assert_array_equal(result.unassigned_targets,
                                  np.setdiff1d(np.arange(m), sigma))


@pytest.mark.parametrize('n, m', [(1, 1), (2, 2), (7, 7), (60, 60), (300, 300), (1, 5),
                                  (40, 90), (250, 400)])
def test_sparse_matches_scipy_on_random_factors(n, m):
    cost = random_cost(n, m, seed=n + m)
    C = cost.dense()
    result = solve_assignment(cost, backend='sparse')
    assert result.objective == pytest.approx(scipy_objective(C), rel=1e-12, abs=1e-9)
    check_certificate(result, C)


@pytest.mark.parametrize('model, n, m', [('double_integrator', 600, 600),
                                         ('quadcopter', 300, 300),
                                         ('double_integrator', 200, 320)])
def test_sparse_matches_scipy_on_lqt_costs(model, n, m):
    sc = builtin_scenario(model, n, targets=m, seed=2)
    pricing = Pricing(sc.models, 'digital', sc.control_period)
    cost = pricing.cost_factors(sc.agent_models, sc.agent_states, sc.target_models,
                                sc.target_states, sc.target_goals)
    C = pricing.cost_matrix(sc.agent_models, sc.agent_states, sc.target_models,
                            sc.target_states, sc.target_goals)
    np.testing.assert_allclose(cost.dense(), C, rtol=1e-12, atol=1e-9 * np.abs(C).max())
    result = solve_assignment(cost, backend='sparse')
    assert result.objective == pytest.approx(scipy_objective(C), rel=1e-12)
    check_certificate(result, C)


def test_mixed_swarm_blocks_match_the_dense_matrix_and_scipy():
    models = {'double_integrator': get_model('double_integrator'),
              'di_heavy': model_from_dict('di_heavy', {'base': 'double_integrator',
                                                       'R': (10 * np.eye(3)).tolist()})}
    sc = builtin_scenario('double_integrator', 120, seed=3)
    pricing = Pricing(models, 'continuous')
    agent_models = (['double_integrator', 'di_heavy'] * 60)
    target_models = ['di_heavy'] * 50 + ['double_integrator'] * 70
    args = (agent_models, sc.agent_states, target_models, sc.target_states, sc.target_goals)
    cost = pricing.cost_factors(*args)
    C = pricing.cost_matrix(*args)
    assert len(cost.blocks) == 4
    np.testing.assert_allclose(cost.dense(), C, rtol=1e-12, atol=1e-9 * np.abs(C).max())
    edges = np.random.default_rng(0).integers(0, 120, size=(2, 500))
    np.testing.assert_allclose(cost.entries(*edges), C[edges[0], edges[1]], rtol=1e-12,
                               atol=1e-9 * np.abs(C).max())
    result = solve_assignment(cost, backend='sparse')
    assert result.objective == pytest.approx(scipy_objective(C), rel=1e-12)
    check_certificate(result, C)


@pytest.mark.parametrize('start', ['multiscale', 'column_term'])
@pytest.mark.parametrize('case', ['integer ties', 'duplicated agents', 'all identical'])
def test_ties_and_duplicates(case, start):
    rng = np.random.default_rng(5)
    n = 150
    if case == 'integer ties':
        X = rng.integers(0, 3, size=(n, 2)).astype(float)
        W = rng.integers(-2, 3, size=(n, 2)).astype(float)
        a, b = rng.integers(0, 2, n).astype(float), rng.integers(0, 2, n).astype(float)
    elif case == 'duplicated agents':
        X = np.repeat(rng.normal(size=(n // 5, 3)), 5, axis=0)
        W = rng.normal(size=(n, 3))
        a, b = np.zeros(n), rng.normal(size=n)
    else:
        X = np.ones((n, 3))
        W = np.repeat(rng.normal(size=(1, 3)), n, axis=0)
        a, b = np.zeros(n), np.zeros(n)
    cost = LowRankCost.single(a, b, X, W)
    C = cost.dense()
    result = solve_assignment(cost, backend='sparse', sparse_start=start)
    assert result.certificate.start == start
    assert result.objective == pytest.approx(scipy_objective(C), rel=1e-12, abs=1e-9)
    check_certificate(result, C)


@pytest.mark.parametrize('fallback, start', [('pot', 'column_term'), ('scipy', 'column_term'),
                                             ('pot', 'multiscale')])
def test_round_limit_falls_back_to_a_dense_solver(fallback, start):
    cost = random_cost(300, 300, seed=600)
    C = cost.dense()
    first = solve_assignment(cost, backend='sparse', sparse_start=start)
    assert first.certificate.rounds > 1          # so one round cannot certify it
    result = solve_assignment(cost, backend='sparse', max_rounds=1, fallback=fallback,
                              sparse_start=start)
    assert result.backend == f'sparse→{fallback}' and result.certificate is None
    assert result.objective == pytest.approx(scipy_objective(C), rel=1e-12)


def test_round_limit_without_room_for_the_dense_fallback_raises(monkeypatch):
    monkeypatch.setattr(assignment_problem, 'DENSE_LIMIT_PAIRS', 1000)
    with pytest.raises(AssignmentError, match=r'a dense solve of 300 × 300 would form'):
        solve_assignment(random_cost(300, 300, seed=600), backend='sparse', max_rounds=1)


@pytest.mark.parametrize('n, m', [(9, 4), (10, 5), (50, 7), (600, 250), (1001, 300)])
def test_more_agents_than_targets_is_sparse_exact_and_balanced(n, m):
    cost = random_cost(n, m, seed=n)
    C = cost.dense()
    result = solve_assignment(cost, backend='sparse')
    assert result.objective == pytest.approx(scipy_objective(C), rel=1e-12)
    assert result.objective == pytest.approx(C[np.arange(n), result.agent_to_target].sum(),
                                             rel=1e-12)
    counts = np.bincount(result.agent_to_target, minlength=m)
    assert counts.min() == n // m and counts.max() == -(-n // m)
    # the certificate is the square problem's: recheck it on that problem's dense matrix
    square, columns = assignment.balanced_square(cost)
    S = square.dense()
    N = S.shape[0]
    cert = result.certificate
    assert cert.certified and len(cert.row_duals) == N
    reduced = S - cert.row_duals[:, None] - cert.column_duals[None, :]
    assert reduced.min() >= -1e-9 * np.abs(C).max()
    assert result.objective - cert.dual_objective <= cert.gap_bound + 1e-9 * np.abs(C).max()
    assert cert.dual_objective <= result.objective + 1e-9 * np.abs(C).max()
    np.testing.assert_array_equal(columns[:m], np.arange(m))
    # a dummy agent on one of the first n // m copies costs the penalty, more than the span
    if N > n:
        assert S[n:, :m * (n // m)].min() > C.max() - C.min()
        assert np.all(S[n:, m * (n // m):] == 0.0)


def test_bad_inputs_are_named():
    with pytest.raises(AssignmentError, match='sparse needs the cost as a LowRankCost'):
        solve_assignment(np.ones((3, 3)), backend='sparse')
    with pytest.raises(AssignmentError, match=r'cost block 0: b\[1\] is not finite'):
        LowRankCost.single(np.zeros(2), np.array([0.0, np.nan]), np.zeros((2, 1)),
                           np.zeros((2, 1)))
    block = random_cost(3, 3).blocks[0]
    with pytest.raises(AssignmentError, match='cost blocks cover 9 pairs, not n·m = 12'):
        LowRankCost((3, 4), [block])
    with pytest.raises(AssignmentError, match='fallback must be one of'):
        solve_assignment(random_cost(3, 3), backend='sparse', fallback='gurobi')
    with pytest.raises(AssignmentError, match="sparse_start must be one of .*, got 'coarse'"):
        solve_assignment(random_cost(3, 3), backend='sparse', sparse_start='coarse')
    with pytest.raises(AssignmentError, match=r'pricing_threads must be an integer ≥ 1, got 0'):
        solve_assignment(random_cost(3, 3), backend='sparse', pricing_threads=0)


def test_distance_factors_are_the_squared_distance_matrix():
    rng = np.random.default_rng(4)
    p, q = rng.normal(size=(30, 3)) * 50 + 200, rng.normal(size=(40, 3)) * 50 + 200
    np.testing.assert_allclose(distance_cost_factors(p, q).dense(),
                               distance_cost_matrix(p, q, 2), rtol=1e-9, atol=1e-7)


@pytest.mark.parametrize('policy, exponent', [('dyn', 1.0), ('emd', 2.0), ('emd', 1.0)])
def test_make_plan_sparse_equals_dense(policy, exponent):
    sc = builtin_scenario('double_integrator', 200, targets=260, seed=7)
    pricing = Pricing(sc.models, 'digital', sc.control_period)
    inputs = dict(agents=PlanSide(range(200), sc.agent_models, sc.agent_states),
                  targets=PlanSide(range(260), sc.target_models, sc.target_states,
                                   sc.target_goals))
    dense = make_plan(pricing, policy, 0.0, **inputs,
                      options=PlanOptions('scipy', emd_exponent=exponent))
    sparse = make_plan(pricing, policy, 0.0, **inputs,
                       options=PlanOptions('sparse', emd_exponent=exponent))
    assert dense.solver == 'scipy' and dense.certificate == {}
    assert sparse.predicted_cost == pytest.approx(dense.predicted_cost, rel=1e-9)
    if policy == 'emd' and exponent == 1.0:          # not low-rank: the dense path
        assert sparse.solver == 'pot' and sparse.certificate == {}
    else:
        assert sparse.solver == 'sparse'
        assert set(sparse.certificate) == {'dual_objective', 'worst_reduced_cost',
                                           'gap_bound', 'pricing_rounds'}
        assert 0.0 <= sparse.certificate['gap_bound'] <= 1e-9 * sparse.predicted_cost + 1e-3


def test_auto_uses_sparse_only_for_large_factored_problems():
    assert assignment.uses_sparse('auto', 500, 500)
    assert not assignment.uses_sparse('auto', 100, 100)
    assert assignment.uses_sparse('auto', 600, 500)              # n > m too (balanced)
    assert assignment.uses_sparse('sparse', 2, 2)
    assert not assignment.uses_sparse('pot', 10 ** 5, 10 ** 5)


def test_sparse_plan_message_round_trip_carries_the_certificate():
    from dot_assign_ros.msg_conversions import ConversionError, msg_to_plan, plan_to_msg
    sc = builtin_scenario('double_integrator', 60, seed=8)
    pricing = Pricing(sc.models, 'digital', sc.control_period)
    plan = make_plan(pricing, 'dyn', 0.0,
                     agents=PlanSide(range(60), sc.agent_models, sc.agent_states),
                     targets=PlanSide(range(60), sc.target_models, sc.target_states,
                                      sc.target_goals),
                     options=PlanOptions('sparse'))
    assert plan.solver == 'sparse' and plan.certificate
    msg = plan_to_msg(plan, sc.target_models)
    back, _ = msg_to_plan(msg)
    assert back == plan and back.certificate == plan.certificate
    assert type(back.certificate['pricing_rounds']) is int
    msg.status[0].values = [kv for kv in msg.status[0].values if kv.key != 'gap_bound']
    with pytest.raises(ConversionError, match="plan: missing value 'gap_bound'"):
        msg_to_plan(msg)


def test_cli_plan_beyond_the_graph_limit_writes_a_certified_plan(tmp_path, capsys):
    import json
    from dot_assign_ros.cli import main
    from dot_assign_ros.core.scenario import MAX_ENTITIES, paper_swarm
    n = MAX_ENTITIES // 2 + 100
    out = tmp_path / 'plan.json'
    assert main(['plan', '--model', 'double_integrator', '--agents', str(n), '--seed', '3',
                 '--backend', 'sparse', '--out', str(out), '--json']) == 0
    summary = json.loads(capsys.readouterr().out)
    written = json.loads(out.read_text())
    assert summary['solver'] == 'sparse' and summary['agents'] == n
    assert summary['certificate']['gap_bound'] <= 1e-9 * summary['predicted_cost']
    targets = written['assignment']['targets']
    assert sorted(targets) == list(range(n))
    swarm = paper_swarm('double_integrator', n, seed=3)
    pricing = Pricing(swarm['models'], 'digital', swarm['control_period'])
    cost = pricing.cost_factors(swarm['agent_models'], swarm['agent_states'],
                                swarm['target_models'], swarm['target_states'], swarm['goals'])
    assert float(cost.entries(np.arange(n), np.array(targets)).sum()) == pytest.approx(
        summary['predicted_cost'], rel=1e-9)
    assert summary['predicted_cost'] == pytest.approx(scipy_objective(cost.dense()), rel=1e-12)


def test_cli_plan_refuses_bad_arguments(capsys):
    from dot_assign_ros.cli import main
    assert main(['plan', '--agents', '4', '--out', 'plan.txt']) == 2
    assert "--out must end in .yaml, .yml or .json, got 'plan.txt'" in capsys.readouterr().err


def test_cli_plan_refuses_a_swarm_beyond_the_plan_limit(capsys):
    from dot_assign_ros.cli import main
    from dot_assign_ros.core.scenario import MAX_ENTITIES, MAX_PLAN_ENTITIES
    assert MAX_PLAN_ENTITIES > MAX_ENTITIES
    agents = MAX_PLAN_ENTITIES // 2 + 1
    assert main(['plan', '--model', 'double_integrator', '--agents', str(agents),
                 '--targets', str(MAX_PLAN_ENTITIES // 2)]) == 2
    err = capsys.readouterr().err
    assert (f'agents = {agents} with targets = {MAX_PLAN_ENTITIES // 2} exceed the plan limit '
            f'of {MAX_PLAN_ENTITIES} entities') in err


def test_candidate_graph_grows_with_the_factor_dimension():
    """2·d neighbours (d = 12 for the quadcopter) leave fewer violating rows than 8 do.

    Counted after the first solve; both reach scipy's optimum with a certificate.
    """
    sc = builtin_scenario('quadcopter', 1000, seed=4)
    pricing = Pricing(sc.models, 'digital', sc.control_period)
    cost = pricing.cost_factors(sc.agent_models, sc.agent_states, sc.target_models,
                                sc.target_states, sc.target_goals)
    assert assignment_sparse._candidate_neighbours(cost) == 24
    assert assignment_sparse._candidate_neighbours(random_cost(5, 5, d=2)) == 8
    C = cost.dense()
    optimum = scipy_objective(C)
    first_round = {}
    for neighbours in (8, None):
        result = assignment_sparse.solve_sparse(cost, 30, 'pot', None, neighbours=neighbours)
        assert result.objective == pytest.approx(optimum, rel=1e-12)
        check_certificate(result, C)
        first_round[neighbours] = result.certificate.history[0]['violating_rows']
    assert first_round[None] < first_round[8] / 2, first_round


def quadcopter_factors(n, seed):
    sc = builtin_scenario('quadcopter', n, seed=seed)
    pricing = Pricing(sc.models, 'digital', sc.control_period)
    return pricing.cost_factors(sc.agent_models, sc.agent_states, sc.target_models,
                                sc.target_states, sc.target_goals)


def test_multiscale_start_is_used_and_reaches_the_plain_starts_optimum(monkeypatch):
    """'auto' starts a 12-dimensional square block multi-scale: same certified optimum.

    With MULTISCALE_SMALLEST lowered, the coarse level is itself solved multi-scale (two
    levels). The start only changes the route: the objective equals scipy's either way.
    """
    cost = quadcopter_factors(600, seed=9)
    C = cost.dense()
    optimum = scipy_objective(C)
    plain = solve_assignment(cost, backend='sparse', sparse_start='column_term')
    assert plain.certificate.start == 'column_term'
    results = {'auto': solve_assignment(cost, backend='sparse')}
    monkeypatch.setattr(assignment_sparse, 'MULTISCALE_SMALLEST', 16)
    results['two levels'] = solve_assignment(cost, backend='sparse', sparse_start='multiscale')
    for result in [plain, *results.values()]:
        assert result.objective == pytest.approx(optimum, rel=1e-12)
        check_certificate(result, C)
    for result in results.values():
        assert result.certificate.start == 'multiscale'
        assert result.certificate.timings['start'] > 0.0
        np.testing.assert_array_equal(result.agent_to_target, plain.agent_to_target)
    # whether it pays is measured in benchmarks/bench_plan.py (--sparse-start)


def test_multiscale_falls_back_to_the_column_term_where_it_does_not_apply():
    """n ≠ m, several blocks, or a 6-dimensional block under 'auto': the column-term start."""
    for cost, start in [(random_cost(300, 300, d=6), 'auto'),
                        (random_cost(300, 300, d=12), 'auto'),
                        (random_cost(200, 300, d=12), 'multiscale'),
                        (random_cost(400, 150, d=12), 'multiscale')]:
        result = solve_assignment(cost, backend='sparse', sparse_start=start)
        expected = ('zero' if cost.shape[0] < cost.shape[1] else
                    'multiscale' if cost.blocks[0].X.shape[1] == 12 and cost.shape[0]
                    == cost.shape[1] else 'column_term')
        assert result.certificate.start == expected, (cost.shape, start)
        assert result.objective == pytest.approx(scipy_objective(cost.dense()), rel=1e-12)


@pytest.mark.numerics
def test_pricing_on_two_threads_gives_the_one_thread_result():
    """Row blocks priced on two threads: the same rounds, pairs, duals and optimum."""
    cost = quadcopter_factors(600, seed=10)
    one = solve_assignment(cost, backend='sparse')
    two = solve_assignment(cost, backend='sparse', pricing_threads=2)
    assert one.objective == two.objective
    np.testing.assert_array_equal(one.agent_to_target, two.agent_to_target)
    np.testing.assert_array_equal(one.certificate.column_duals, two.certificate.column_duals)
    assert ([h['priced_pairs'] for h in one.certificate.history]
            == [h['priced_pairs'] for h in two.certificate.history])
    check_certificate(two, cost.dense())
