# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Oracle tests of the LQT pricing: closed forms against direct integration.

Every closed-form cost ``z̃ᵀPz̃`` is checked against an independent computation
in the original coordinates (agent ``ẋ = A x + B u``, target under its own LQR
regulator), integrated by ``solve_ivp`` (DOP853, rtol 1e-11) with the stage
cost ``(x − y)ᵀQ(x − y) + uᵀRu`` as an extra state. Initial states are drawn
from the paper's ranges (section "Simulation Results"); goals are rest states.
"""

from dot_assign_ros.core.lqt import (check_goals, ContinuousLQT, DigitalLQT,
                                     recommended_control_period, TargetRegulator, zoh_discretize)
from dot_assign_ros.core.models import get_model, model_from_dict, ModelError
from dot_assign_ros.core.planning import Pricing
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import (eigh, eigvalsh, expm, solve_continuous_are, solve_continuous_lyapunov,
                          solve_discrete_lyapunov)

HEAVY = {'base': 'double_integrator', 'R': [[10, 0, 0], [0, 10, 0], [0, 0, 10]]}


def model(name):
    if name == 'di_heavy':
        return model_from_dict('di_heavy', HEAVY)
    return get_model(name)


def paper_states(name, rng, k):
    """Agents, targets, goals (k, d) drawn from the paper's ranges for ``name``."""
    if name in ('double_integrator', 'di_heavy'):
        agents = np.hstack([rng.uniform(-1000, 1000, (k, 3)), rng.uniform(-5000, 5000, (k, 3))])
        targets = np.hstack([rng.uniform(-1000, 1000, (k, 3)),
                             rng.uniform(-1000, 1000, (k, 3))])
        goals = np.hstack([rng.uniform(-1000, 1000, (k, 3)), np.zeros((k, 3))])
        return agents, targets, goals

    def draw(speed):
        return np.hstack([rng.uniform(-100, 100, (k, 3)),
                          rng.uniform(-2 * np.pi, 2 * np.pi, (k, 3)),
                          rng.uniform(-speed, speed, (k, 3)),
                          rng.uniform(-25, 25, (k, 3))])

    agents, targets = draw(500), draw(50)
    goals = np.hstack([rng.uniform(-100, 100, (k, 3)), np.zeros((k, 9))])
    return agents, targets, goals


def slowest_time_constant(lqt):
    return 1.0 / np.abs(lqt.closed_loop_poles().real).min()


def lyapunov_cost(F_cl, Q_cl):
    """P with ∫₀^∞ zᵀQ_cl z dt = z₀ᵀPz₀ along ż = F_cl z (continuous)."""
    return solve_continuous_lyapunov(F_cl.T, -Q_cl)


# --------------------------------------------------------------------------- continuous

PAIRS = [('double_integrator', 'double_integrator'), ('quadcopter', 'quadcopter'),
         ('di_heavy', 'double_integrator'), ('double_integrator', 'di_heavy')]


@pytest.mark.parametrize('seed', [0, 1, 2])
@pytest.mark.parametrize('agent_name,target_name', PAIRS)
def test_continuous_cost_matches_integrated_closed_loop(agent_name, target_name, seed):
    agent, target = model(agent_name), model(target_name)
    lqt = ContinuousLQT(agent, target)
    rng = np.random.default_rng(seed)
    x0, y0, g = (a[0] for a in paper_states(agent_name, rng, 1))
    d = agent.state_dim
    closed_form = float(lqt.pair_costs(x0[None], y0[None], g[None])[0])
    regulator = lqt.target

    def rhs(_t, s):
        x, y = s[:d], s[d:2 * d]
        u = lqt.control(x[None], y[None], g[None])[0]
        u_t = regulator.control(y[None], g[None])[0]
        e = x - y
        return np.concatenate([agent.A @ x + agent.B @ u, target.A @ y + target.B @ u_t,
                               [e @ agent.Q @ e + u @ agent.R @ u]])

    horizon = 25.0 * slowest_time_constant(lqt)
    s0 = np.concatenate([x0, y0, [0.0]])
    sol = solve_ivp(rhs, (0.0, horizon), s0, method='DOP853', rtol=1e-11,
                    atol=1e-12 * np.abs(s0).max())
    assert sol.success
    end = sol.y[:, -1]
    integrated = end[-1]
    # The transient has died: the tail left beyond the horizon is negligible.
    tail = lqt.pair_costs(end[None, :d], end[None, d:2 * d], g[None])[0]
    assert tail <= 1e-12 * closed_form
    assert closed_form > 0
    assert integrated == pytest.approx(closed_form, rel=1e-6)


@pytest.mark.parametrize('agent_name,target_name', PAIRS)
def test_continuous_design_is_the_care_optimum(agent_name, target_name):
    agent, target = model(agent_name), model(target_name)
    lqt = ContinuousLQT(agent, target)
    P, K = lqt.P, lqt.K
    R = agent.R
    residual = (lqt.F.T @ P + P @ lqt.F - P @ lqt.G @ np.linalg.solve(R, lqt.G.T) @ P
                + lqt.Q_z)
    assert np.abs(residual).max() <= 1e-7 * max(1.0, np.abs(P).max())
    np.testing.assert_allclose(K, np.linalg.solve(R, lqt.G.T @ P), rtol=1e-8,
                               atol=1e-10 * np.abs(K).max())
    assert np.all(lqt.closed_loop_poles().real < 0)
    # Any other stabilizing gain costs more (P' − P ⪰ 0), first order or not.
    rng = np.random.default_rng(5)
    for _ in range(3):
        K2 = K * (1 + 0.05 * rng.standard_normal(K.shape))
        F_cl = lqt.F - lqt.G @ K2
        if np.linalg.eigvals(F_cl).real.max() >= 0:
            continue
        P2 = lyapunov_cost(F_cl, lqt.Q_z + K2.T @ R @ K2)
        assert eigvalsh(P2 - P).min() >= -1e-8 * np.abs(P).max()


@pytest.mark.parametrize('name', ['double_integrator', 'quadcopter', 'di_heavy'])
def test_target_regulator_is_the_lqr_of_its_own_model(name):
    target = model(name)
    regulator = TargetRegulator.design(target)
    X = solve_continuous_are(target.A, target.B, target.Q, target.R)
    K = np.linalg.solve(target.R, target.B.T @ X)
    np.testing.assert_allclose(regulator.K, K, rtol=1e-7, atol=1e-9 * np.abs(K).max())
    np.testing.assert_allclose(regulator.A_cl, target.A - target.B @ K, rtol=1e-7,
                               atol=1e-9 * np.abs(target.A - target.B @ K).max())
    np.testing.assert_allclose(regulator.transition(0.03), expm(regulator.A_cl * 0.03),
                               rtol=1e-12, atol=1e-14)


# --------------------------------------------------------------------------- digital

DIGITAL_CASES = [('double_integrator', 0.02), ('double_integrator', 0.05), ('quadcopter', 0.01)]


def zoh_run(lqt, x, y, g, tail_rel=1e-16):
    """Sum of exact interval costs along the ZOH run until the tail is ≤ tail_rel."""
    agent = lqt.agent_model
    Phi_a, Gamma_a = zoh_discretize(agent, lqt.period)
    E_t = lqt.target.transition(lqt.period)
    steps = int(np.ceil(np.log(tail_rel) / (2 * np.log(lqt.spectral_radius)))) + 50
    total = np.zeros(len(x))
    for _ in range(steps):
        u = lqt.control(x, y, g)
        total += lqt.interval_cost(lqt.shifted(x, y, g), u)
        x = x @ Phi_a.T + u @ Gamma_a.T
        y = g + (y - g) @ E_t.T
    return total, x, y


@pytest.mark.parametrize('seed', [0, 1, 2])
@pytest.mark.parametrize('name,period', DIGITAL_CASES)
def test_digital_cost_equals_sum_of_exact_interval_costs(name, period, seed):
    m = model(name)
    lqt = DigitalLQT(m, m, period)
    x, y, g = paper_states(name, np.random.default_rng(seed), 4)
    closed_form = lqt.pair_costs(x, y, g)
    total, x_end, y_end = zoh_run(lqt, x, y, g)
    assert np.all(lqt.pair_costs(x_end, y_end, g) <= 1e-14 * closed_form)
    np.testing.assert_allclose(total, closed_form, rtol=1e-9)


@pytest.mark.parametrize('seed', [0, 1])
@pytest.mark.parametrize('name,period', DIGITAL_CASES)
def test_digital_cost_equals_integrated_sampled_data_loop(name, period, seed):
    """Integrate the continuous plant and stage cost interval by interval, u held."""
    agent = model(name)
    lqt = DigitalLQT(agent, agent, period)
    x, y, g = paper_states(name, np.random.default_rng(100 + seed), 2)
    closed_form = lqt.pair_costs(x, y, g)
    k, d = x.shape
    A, B, Q, R = agent.A, agent.B, agent.Q, agent.R
    K_t = lqt.target.K
    atol = 1e-12 * max(np.abs(x).max(), np.abs(y).max())
    cost = np.zeros(k)
    steps = 0
    # Integrate until the closed-form tail left is ≤ 1e-9 of the cost (1000× below the check).
    while np.any(lqt.pair_costs(x, y, g) > 1e-9 * closed_form):
        steps += 1
        assert steps < 5000
        u = lqt.control(x, y, g)                      # held over the interval

        def rhs(_t, s, u=u):
            xx = s[:k * d].reshape(k, d)
            yy = s[k * d:2 * k * d].reshape(k, d)
            e = xx - yy
            dx = xx @ A.T + u @ B.T
            dy = yy @ A.T - (yy - g) @ K_t.T @ B.T
            dc = np.einsum('ki,ij,kj->k', e, Q, e) + np.einsum('ki,ij,kj->k', u, R, u)
            return np.concatenate([dx.ravel(), dy.ravel(), dc])

        s0 = np.concatenate([x.ravel(), y.ravel(), np.zeros(k)])
        sol = solve_ivp(rhs, (0.0, period), s0, method='DOP853', rtol=1e-11, atol=atol)
        s = sol.y[:, -1]
        x, y = s[:k * d].reshape(k, d), s[k * d:2 * k * d].reshape(k, d)
        cost += s[2 * k * d:]
    np.testing.assert_allclose(cost, closed_form, rtol=1e-6)


@pytest.mark.parametrize('name,period', DIGITAL_CASES)
def test_digital_design_solves_the_dare_and_is_optimal(name, period):
    m = model(name)
    lqt = DigitalLQT(m, m, period)
    n = lqt.Phi.shape[0]
    W = lqt.W
    N1, R1 = W[:n, n:], W[n:, n:]
    Phi, Gamma, P = lqt.Phi, lqt.Gamma, lqt.P
    K = np.linalg.solve(R1 + Gamma.T @ P @ Gamma, Gamma.T @ P @ Phi + N1.T)
    np.testing.assert_allclose(lqt.K, K, rtol=1e-7, atol=1e-9 * np.abs(K).max())
    # Exact discretization of (F, G) matches an independent expm of [[F, G], [0, 0]].
    du = lqt.G.shape[1]
    M = np.zeros((n + du, n + du))
    M[:n, :n], M[:n, n:] = lqt.F, lqt.G
    E = expm(M * period)
    np.testing.assert_allclose(Phi, E[:n, :n], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(Gamma, E[:n, n:], rtol=1e-10, atol=1e-14)
    # P is the cost of K; any nearby gain costs more.
    rng = np.random.default_rng(11)
    for _ in range(3):
        K2 = K * (1 + 0.05 * rng.standard_normal(K.shape))
        Phi_cl = Phi - Gamma @ K2
        if np.abs(np.linalg.eigvals(Phi_cl)).max() >= 1:
            continue
        L = np.vstack([np.eye(n), -K2])
        P2 = solve_discrete_lyapunov(Phi_cl.T, L.T @ W @ L)
        assert eigvalsh(P2 - P).min() >= -1e-8 * np.abs(P).max()


#: Upper bounds on the digital excess over the continuous optimum, measured over
#: paper-range states (mean / worst pair seen in 10⁶ draws): DI 0.02 s 0.07 % / 0.10 %,
#: DI 0.05 s 0.43 % / 0.62 %, quadcopter 0.01 s 0.58 % / 17 % (fast attitude modes).
EXCESS_BOUNDS = {('double_integrator', 0.02): (0.002, 0.002),
                 ('double_integrator', 0.05): (0.01, 0.01),
                 ('quadcopter', 0.01): (0.01, 0.25)}


@pytest.mark.parametrize('name,period', DIGITAL_CASES)
def test_digital_cost_is_above_and_near_the_continuous_optimum(name, period):
    m = model(name)
    continuous = ContinuousLQT(m, m)
    digital = DigitalLQT(m, m, period)
    # Holding u is a restriction of the continuous input: P_d − P_c ⪰ 0 (to round-off).
    gap = eigvalsh(digital.P - continuous.P)
    assert gap.min() >= -1e-9 * np.abs(digital.P).max()
    x, y, g = paper_states(name, np.random.default_rng(3), 400)
    J_c = continuous.pair_costs(x, y, g)
    J_d = digital.pair_costs(x, y, g)
    assert np.all(J_d >= J_c * (1 - 1e-12))
    mean_bound, max_bound = EXCESS_BOUNDS[(name, period)]
    assert J_d.sum() / J_c.sum() - 1 <= mean_bound
    assert np.max(J_d / J_c - 1) <= max_bound
    # And the excess is real, not zero: the digital design is not the continuous one.
    assert J_d.sum() / J_c.sum() - 1 > 1e-5


def test_documented_periods():
    assert recommended_control_period(get_model('double_integrator')) == 0.02
    assert recommended_control_period(get_model('quadcopter')) == 0.01
    heavy = model('di_heavy')
    fastest = np.abs(ContinuousLQT(heavy, heavy).closed_loop_poles()).max()
    assert recommended_control_period(heavy) == pytest.approx(0.1 / fastest, rel=1e-12)


def test_continuous_quadcopter_design_held_at_100_hz_diverges():
    quad = get_model('quadcopter')
    digital = DigitalLQT(quad, quad, 0.01)
    continuous = ContinuousLQT(quad, quad)
    held = np.abs(np.linalg.eigvals(digital.Phi - digital.Gamma @ continuous.K)).max()
    assert held > 1.0
    radius = np.abs(np.linalg.eigvals(digital.Phi - digital.Gamma @ digital.K)).max()
    assert radius == pytest.approx(digital.spectral_radius, rel=1e-12)
    assert radius == pytest.approx(0.978, abs=5e-4)
    # The reason: the continuous design has modes far faster than 1/h.
    assert np.abs(continuous.closed_loop_poles()).max() > 200


def test_digital_period_must_be_positive_and_finite():
    di = get_model('double_integrator')
    for bad in (0, 0.0, -1, -0.02, float('nan'), float('inf'), '0.02', None):
        with pytest.raises(ModelError, match='control_period'):
            DigitalLQT(di, di, bad)


# --------------------------------------------------------------------------- cost matrix

@pytest.mark.parametrize('n,m', [(1, 1), (3, 7), (9, 4), (25, 25)])
@pytest.mark.parametrize('design', ['continuous', 'digital'])
@pytest.mark.parametrize('name', ['double_integrator', 'quadcopter'])
def test_cost_matrix_equals_pair_costs(name, design, n, m):
    mod = get_model(name)
    lqt = (ContinuousLQT(mod, mod) if design == 'continuous'
           else DigitalLQT(mod, mod, recommended_control_period(mod)))
    rng = np.random.default_rng(n * 100 + m)
    x, _, _ = paper_states(name, rng, n)
    _, y, g = paper_states(name, rng, m)
    C = lqt.cost_matrix(x, y, g)
    assert C.shape == (n, m)
    ii, jj = np.meshgrid(np.arange(n), np.arange(m), indexing='ij')
    direct = lqt.pair_costs(x[ii.ravel()], y[jj.ravel()], g[jj.ravel()]).reshape(n, m)
    np.testing.assert_allclose(C, direct, rtol=1e-9)
    # The written-in-place variant gives the same numbers.
    out = np.full((n, m), np.nan)
    returned = lqt.cost_matrix(x, y, g, out=out)
    assert returned is out
    np.testing.assert_array_equal(out, C)


def test_cost_matrix_with_agents_at_their_goal_is_small_and_accurate():
    """Costs near zero next to costs near 1e9: absolute error stays at round-off scale."""
    mod = get_model('double_integrator')
    lqt = ContinuousLQT(mod, mod)
    rng = np.random.default_rng(4)
    x, y, g = paper_states('double_integrator', rng, 6)
    x[:3] = g[:3]
    y[:3] = g[:3]
    C = lqt.cost_matrix(x, y, g)
    assert np.abs(np.diag(C)[:3]).max() <= 1e-9 * np.abs(C).max()
    ii, jj = np.meshgrid(np.arange(6), np.arange(6), indexing='ij')
    direct = lqt.pair_costs(x[ii.ravel()], y[jj.ravel()], g[jj.ravel()]).reshape(6, 6)
    np.testing.assert_allclose(C, direct, rtol=1e-9, atol=1e-10 * np.abs(C).max())


def test_check_goals_refuses_a_moving_goal():
    di = get_model('double_integrator')
    goals = np.zeros((2, 6))
    goals[:, :3] = [[1.0, 2.0, 3.0], [-4.0, 5.0, 6.0]]
    np.testing.assert_array_equal(check_goals(di, goals), goals)
    goals[1, 4] = 0.5
    with pytest.raises(ModelError, match=r'target_goals\[1\].*not a rest state'):
        check_goals(di, goals)
    quad = get_model('quadcopter')
    level = np.zeros(12)
    level[:4] = [10.0, -20.0, 5.0, 1.0]              # yaw is a rest state of the linearization
    check_goals(quad, level[None])
    tilted = level.copy()
    tilted[4] = 0.1                                   # pitch accelerates: u̇ = −g θ
    with pytest.raises(ModelError, match='not a rest state'):
        check_goals(quad, tilted[None])
    with pytest.raises(ModelError, match='finite'):
        check_goals(di, np.full((1, 6), np.nan))
    with pytest.raises(ModelError, match='shape'):
        check_goals(di, np.zeros((1, 5)))


def test_cost_is_invariant_to_a_common_shift_of_positions():
    """Rest states form a subspace: moving agent, target and goal together changes nothing."""
    mod = get_model('quadcopter')
    lqt = DigitalLQT(mod, mod, 0.01)
    x, y, g = paper_states('quadcopter', np.random.default_rng(8), 5)
    shift = np.zeros(12)
    shift[:3] = [300.0, -200.0, 50.0]
    np.testing.assert_allclose(lqt.pair_costs(x + shift, y + shift, g + shift),
                               lqt.pair_costs(x, y, g), rtol=1e-9)


def test_generalized_eigen_spread_is_finite():
    """P_c is positive definite, so every direction has a finite digital/continuous ratio."""
    mod = get_model('double_integrator')
    Pc = ContinuousLQT(mod, mod).P
    Pd = DigitalLQT(mod, mod, 0.02).P
    assert eigvalsh(Pc).min() > 0
    ratios = eigh(Pd, Pc, eigvals_only=True)
    assert ratios.min() >= 1 - 1e-9
    assert ratios.max() <= 1.01


# --------------------------------------------------------------------------- pricing

@pytest.mark.parametrize('mode', ['continuous', 'digital'])
@pytest.mark.parametrize('n,m', [(3, 2), (17, 11), (60, 5)])
def test_heterogeneous_pricing_matrix_equals_pair_costs(mode, n, m):
    models = {'double_integrator': get_model('double_integrator'), 'di_heavy': model('di_heavy')}
    pricing = Pricing(models, mode, 0.02)
    rng = np.random.default_rng(n + m)
    names = np.array(['double_integrator', 'di_heavy'])
    agent_models = list(names[rng.integers(0, 2, n)])
    target_models = list(names[rng.integers(0, 2, m)])
    agent_models[:2] = ['double_integrator', 'di_heavy']          # both classes present
    target_models[:2] = ['di_heavy', 'double_integrator']
    x, _, _ = paper_states('double_integrator', rng, n)
    _, y, g = paper_states('double_integrator', rng, m)
    C = pricing.cost_matrix(agent_models, x, target_models, y, g)
    assert C.shape == (n, m)
    ii, jj = np.meshgrid(np.arange(n), np.arange(m), indexing='ij')
    ii, jj = ii.ravel(), jj.ravel()
    direct = pricing.pair_costs([agent_models[i] for i in ii], x[ii],
                                [target_models[j] for j in jj], y[jj], g[jj]).reshape(n, m)
    np.testing.assert_allclose(C, direct, rtol=1e-9)
    # Each entry is the design of its own model pair (weights differ, so prices differ).
    design = DigitalLQT if mode == 'digital' else ContinuousLQT
    args = (0.02,) if mode == 'digital' else ()
    for i, j in ((0, 0), (0, 1), (1, 0), (1, 1)):
        lqt = design(models[agent_models[i]], models[target_models[j]], *args)
        assert C[i, j] == pytest.approx(lqt.pair_costs(x[i:i + 1], y[j:j + 1],
                                                       g[j:j + 1])[0], rel=1e-9)
    assert len({round(C[0, 0] / C[1, 0], 9), 1.0}) == 2          # heavy R prices differently
    # One Riccati solve per model pair, however many agents and targets.
    assert pricing.riccati_solves == 4
    pricing.cost_matrix(agent_models, x, target_models, y, g)
    assert pricing.riccati_solves == 4


def test_pricing_prepare_designs_each_pair_once_up_front():
    models = {'double_integrator': get_model('double_integrator'),
              'quadcopter': get_model('quadcopter')}
    pricing = Pricing(models, 'digital', 0.01)
    pricing.prepare(['double_integrator'] * 3, ['double_integrator', 'double_integrator'])
    assert pricing.riccati_solves == 1
    pricing.prepare(['quadcopter'], ['quadcopter', 'quadcopter'])
    assert pricing.riccati_solves == 2
    for name in models:
        x, y, g = paper_states(name, np.random.default_rng(1), 4)
        pricing.cost_matrix([name] * 4, x, [name] * 4, y, g)
    assert pricing.riccati_solves == 2           # nothing left to design


def test_pricing_solves_one_riccati_for_a_homogeneous_swarm():
    mod = get_model('quadcopter')
    pricing = Pricing({'quadcopter': mod}, 'digital', 0.01)
    for k in (1, 8, 50):
        x, y, g = paper_states('quadcopter', np.random.default_rng(k), k)
        C = pricing.cost_matrix(['quadcopter'] * k, x, ['quadcopter'] * k, y, g)
        assert C.shape == (k, k)
        assert pricing.riccati_solves == 1
    with pytest.raises(ValueError, match='mode'):
        Pricing({'quadcopter': mod}, 'analog')


def test_cost_matrix_rejects_bad_inputs_naming_them():
    from dot_assign_ros.core.models import ModelError
    from dot_assign_ros.core.planning import Pricing
    from dot_assign_ros.core.scenario import builtin_scenario
    sc = builtin_scenario('double_integrator', 3, seed=0)
    pricing = Pricing(sc.models, 'digital', sc.control_period)
    args = [sc.agent_models, sc.agent_states, sc.target_models, sc.target_states,
            sc.target_goals]
    bad = list(args)
    bad[1] = sc.agent_states.copy()
    bad[1][1, 4] = float('nan')
    with pytest.raises(ModelError, match=r'agent_states\[1, 4\] is nan'):
        pricing.cost_matrix(*bad)
    bad = list(args)
    bad[3] = sc.target_states[:, :5]
    with pytest.raises(ModelError, match=r'target_states must have shape \(k, 6\)'):
        pricing.cost_matrix(*bad)
    bad = list(args)
    bad[4] = sc.target_goals[:2]
    with pytest.raises(ModelError, match=r'goals must have shape \(3, 6\), got \(2, 6\)'):
        pricing.cost_matrix(*bad)
    bad = list(args)
    bad[1] = np.vstack([sc.agent_states, sc.agent_states[:1] + np.inf])
    with pytest.raises(ModelError, match=r'agent_states\[3, 0\] is inf'):
        pricing.cost_matrix(*bad)


@pytest.mark.parametrize('name, period, duration', [('double_integrator', 0.05, 30.0),
                                                    ('quadcopter', 0.01, 5.0)])
def test_delay_margin_is_where_the_world_run_with_late_commands_starts_to_diverge(
        name, period, duration):
    """The oracle: the world (exact ZOH at fine steps) with every command late by δ.

    ideal_live_run holds each command from the first fine step at or after its tick + δ,
    uncompensated: below the margin the run converges, above it the cost explodes.
    """
    from dot_assign_ros.core.live_world import ideal_live_run
    from dot_assign_ros.core.scenario import builtin_scenario
    substeps = 20
    step = period / substeps
    margin = DigitalLQT(model(name), model(name), period).delay_margin()
    below = np.floor(0.95 * margin / step) * step
    above = np.ceil(1.1 * margin / step) * step
    assert 0 < below < margin < above
    sc = builtin_scenario(name, 2, seed=0, duration=duration, control_period=period)
    assert ideal_live_run(sc, latency=below, substeps=substeps).total_over_optimum < 10
    assert ideal_live_run(sc, latency=above, substeps=substeps).total_over_optimum > 1e6


def test_delay_margin_of_the_paper_designs():
    """The quadcopter's 100 Hz design tolerates a few ms; the DI's a few periods."""
    quad, di = model('quadcopter'), model('double_integrator')
    assert 0.002 < DigitalLQT(quad, quad, 0.01).delay_margin() < 0.003
    assert 0.1 < DigitalLQT(di, di, 0.02).delay_margin() < 0.14
    lqt = DigitalLQT(di, di, 0.02)
    assert lqt.delayed_spectral_radius(0.0) == pytest.approx(lqt.spectral_radius, rel=1e-9)
    with pytest.raises(ValueError, match='delay must be finite and >= 0 s, got -0.1'):
        lqt.delayed_spectral_radius(-0.1)
    # A margin past the search limit is reported as none found.
    assert lqt.delay_margin(limit=0.05) == float('inf')
