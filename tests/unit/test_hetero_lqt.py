# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Oracle tests of output tracking: agents and targets of different models.

An agent of model a tracks a target of model t on the output error
``e = C_a x − C_t y`` with stage cost ``eᵀQ_e e + (x − x̄)ᵀQ_self(x − x̄) + uᵀRu``,
shifted by the agent's rest state x̄ (A_a x̄ = 0, C_a x̄ = C_t g). Every closed form
``z̃ᵀPz̃`` is checked against an independent computation in the original, unshifted
coordinates: ``solve_ivp`` (DOP853, rtol 1e-11) of the continuous closed loop with the
cost as an extra state, and for the digital design the sum of exact per-interval costs
along the ZOH run, each from a matrix exponential of the plant, the target's affine
closed loop and the held input (not the design's own Van Loan blocks).
"""

import dataclasses

from dot_assign_ros.core.assignment import AssignmentError, solve_assignment
from dot_assign_ros.core.lqt import ContinuousLQT, DigitalLQT, TrackingError
from dot_assign_ros.core.models import (get_model, LinearModel, ModelError,
                                        WORLD_POSITION_VELOCITY)
from dot_assign_ros.core.planning import Pricing
import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.linalg import expm, solve_continuous_are

DI, QUAD = 'double_integrator', 'quadcopter'
BUILTIN_PAIRS = [(DI, DI), (DI, QUAD), (QUAD, DI), (QUAD, QUAD)]
PERIOD = {DI: 0.02, QUAD: 0.01}


def paper_states(name, rng, k, role):
    """States (k, d) from the paper's ranges; role 'agent', 'target' or 'goal'."""
    if name == DI:
        if role == 'goal':
            return np.hstack([rng.uniform(-1000, 1000, (k, 3)), np.zeros((k, 3))])
        speed = 5000 if role == 'agent' else 1000
        return np.hstack([rng.uniform(-1000, 1000, (k, 3)), rng.uniform(-speed, speed, (k, 3))])
    if role == 'goal':
        return np.hstack([rng.uniform(-100, 100, (k, 3)), np.zeros((k, 9))])
    speed = 500 if role == 'agent' else 50
    return np.hstack([rng.uniform(-100, 100, (k, 3)), rng.uniform(-2 * np.pi, 2 * np.pi, (k, 3)),
                      rng.uniform(-speed, speed, (k, 3)), rng.uniform(-25, 25, (k, 3))])


def pair_states(agent_name, target_name, seed, k=1):
    rng = np.random.default_rng(seed)
    return (paper_states(agent_name, rng, k, 'agent'), paper_states(target_name, rng, k, 'target'),
            paper_states(target_name, rng, k, 'goal'))


def target_gain(target):
    """The target's LQR gain, from scipy (independent of the design's python-control)."""
    X = solve_continuous_are(target.A, target.B, target.Q, target.R)
    return np.linalg.solve(target.R, target.B.T @ X)


def stage_weight(agent, target, rest_map):
    """S with stage cost = [x; y; g]ᵀ S [x; y; g] in unshifted coordinates, from the models.

    Same state vector: (x − y)ᵀ Q_a (x − y). Otherwise eᵀQ_e e + (x − M g)ᵀ Q_self (x − M g)
    with e = C_a x − C_t y (the goal's rows vanish from e since C_a M g = C_t g is checked
    separately).
    """
    da, dt = agent.state_dim, target.state_dim
    if agent.state_names == target.state_names:
        E = np.hstack([np.eye(da), -np.eye(dt), np.zeros((da, dt))])
        return E.T @ agent.Q @ E
    E = np.hstack([agent.C, -target.C, np.zeros((agent.C.shape[0], dt))])
    X = np.hstack([np.eye(da), np.zeros((da, dt)), -rest_map])
    return E.T @ agent.Q_e @ E + X.T @ agent.Q_self @ X


def check_rest_map(lqt, goals):
    """x̄ = M g is a rest state of the agent whose output is the goal's."""
    a, t = lqt.agent_model, lqt.target_model
    x_bar = lqt.rest_states(goals)
    scale = np.abs(goals).max()
    assert np.abs(x_bar @ a.A.T).max() <= 1e-9 * scale
    if not lqt.state_tracking:
        np.testing.assert_allclose(x_bar @ a.C.T, goals @ t.C.T, rtol=0, atol=1e-9 * scale)


def slowest_time_constant(lqt):
    return 1.0 / np.abs(lqt.closed_loop_poles().real).min()


# --------------------------------------------------------------------------- continuous

@pytest.mark.parametrize('seed', [0, 1])
@pytest.mark.parametrize('agent_name,target_name', BUILTIN_PAIRS)
def test_continuous_cost_matches_integrated_closed_loop(agent_name, target_name, seed):
    agent, target = get_model(agent_name), get_model(target_name)
    lqt = ContinuousLQT(agent, target)
    x0, y0, g = (v[0] for v in pair_states(agent_name, target_name, seed))
    check_rest_map(lqt, g[None])
    da, dt = agent.state_dim, target.state_dim
    S = stage_weight(agent, target, lqt.M)
    K_t = target_gain(target)
    closed_form = float(lqt.pair_costs(x0[None], y0[None], g[None])[0])

    def rhs(_t, s):
        x, y = s[:da], s[da:da + dt]
        u = lqt.control(x[None], y[None], g[None])[0]
        w = np.concatenate([x, y, g])
        return np.concatenate([agent.A @ x + agent.B @ u,
                               target.A @ y - target.B @ (K_t @ (y - g)),
                               [w @ S @ w + u @ agent.R @ u]])

    horizon = 25.0 * slowest_time_constant(lqt)
    s0 = np.concatenate([x0, y0, [0.0]])
    sol = solve_ivp(rhs, (0.0, horizon), s0, method='DOP853', rtol=1e-11,
                    atol=1e-12 * np.abs(s0).max())
    assert sol.success
    end = sol.y[:, -1]
    tail = lqt.pair_costs(end[None, :da], end[None, da:da + dt], g[None])[0]
    assert tail <= 1e-12 * closed_form
    assert closed_form > 0
    assert end[-1] == pytest.approx(closed_form, rel=1e-6)


@pytest.mark.parametrize('agent_name,target_name', [(DI, QUAD), (QUAD, DI)])
def test_cross_design_solves_the_full_care(agent_name, target_name):
    """The lifted P solves the CARE of the full augmented system; K = R⁻¹GᵀP."""
    lqt = ContinuousLQT(get_model(agent_name), get_model(target_name))
    P, F, G, R = lqt.P, lqt.F, lqt.G, lqt.agent_model.R
    residual = F.T @ P + P @ F - P @ G @ np.linalg.solve(R, G.T @ P) + lqt.Q_z
    assert np.abs(residual).max() <= 1e-7 * np.abs(P).max()
    np.testing.assert_allclose(lqt.K, np.linalg.solve(R, G.T @ P), rtol=1e-7,
                               atol=1e-9 * np.abs(lqt.K).max())
    assert np.all(lqt.closed_loop_poles().real < 0)


# --------------------------------------------------------------------------- digital

def interval_propagator(agent, target, K_t, M, S, period):
    """E = expm(L h) of w = [x; y; g; u; c] (u held, c the accrued cost), L built here."""
    da, dt, du = agent.state_dim, target.state_dim, agent.input_dim
    nw = da + 2 * dt + du
    L = np.zeros((nw, nw))
    L[:da, :da] = agent.A
    L[:da, da + 2 * dt:] = agent.B
    L[da:da + dt, da:da + dt] = target.A - target.B @ K_t
    L[da:da + dt, da + dt:da + 2 * dt] = target.B @ K_t
    W = np.zeros((nw, nw))                       # stage cost = wᵀ W w
    W[:da + 2 * dt, :da + 2 * dt] = S
    W[da + 2 * dt:, da + 2 * dt:] = agent.R
    # Van Loan for the cost integral, written out: expm([[−Lᵀ, W], [0, L]] h).
    big = np.block([[-L.T, W], [np.zeros((nw, nw)), L]]) * period
    E = expm(big)
    Phi = E[nw:, nw:]
    return Phi, Phi.T @ E[:nw, nw:]


@pytest.mark.parametrize('seed', [0, 1])
@pytest.mark.parametrize('agent_name,target_name', BUILTIN_PAIRS)
def test_digital_cost_equals_sum_of_exact_interval_costs(agent_name, target_name, seed):
    agent, target = get_model(agent_name), get_model(target_name)
    period = min(PERIOD[agent_name], PERIOD[target_name])
    lqt = DigitalLQT(agent, target, period)
    x, y, g = pair_states(agent_name, target_name, 10 + seed, k=3)
    check_rest_map(lqt, g)
    closed_form = lqt.pair_costs(x, y, g)
    da, dt = agent.state_dim, target.state_dim
    Phi, W = interval_propagator(agent, target, target_gain(target), lqt.M,
                                 stage_weight(agent, target, lqt.M), period)
    total = np.zeros(len(x))
    steps = int(np.ceil(np.log(1e-16) / (2 * np.log(lqt.spectral_radius)))) + 50
    for _ in range(steps):
        u = lqt.control(x, y, g)
        w = np.hstack([x, y, g, u])
        total += np.einsum('ki,ij,kj->k', w, W, w)
        w = w @ Phi.T
        x, y = w[:, :da], w[:, da:da + dt]
    assert np.all(lqt.pair_costs(x, y, g) <= 1e-14 * closed_form)
    np.testing.assert_allclose(total, closed_form, rtol=1e-6)


@pytest.mark.parametrize('agent_name,target_name', [(DI, QUAD), (QUAD, DI)])
def test_digital_cross_cost_is_above_and_near_the_continuous_optimum(agent_name, target_name):
    agent, target = get_model(agent_name), get_model(target_name)
    continuous = ContinuousLQT(agent, target)
    digital = DigitalLQT(agent, target, 0.01)
    x, y, g = pair_states(agent_name, target_name, 3, k=200)
    J_c, J_d = continuous.pair_costs(x, y, g), digital.pair_costs(x, y, g)
    assert np.all(J_d >= J_c * (1 - 1e-9))
    assert 1e-6 < J_d.sum() / J_c.sum() - 1 < 0.02


# --------------------------------------------------------------------------- same model

def legacy_state_tracking(agent, target, period=None):
    """The pre-output-tracking design, written out: H = [I, −I], Q_z = HᵀQH on full (F, G)."""
    import control
    d = agent.state_dim
    K_t = np.asarray(control.lqr(target.A, target.B, target.Q, target.R)[0])
    F = np.block([[agent.A, np.zeros((d, d))], [np.zeros((d, d)), target.A - target.B @ K_t]])
    G = np.vstack([agent.B, np.zeros((d, agent.input_dim))])
    H = np.hstack([np.eye(d), -np.eye(d)])
    Q_z = H.T @ agent.Q @ H
    if period is None:
        P = np.asarray(control.care(F, G, Q_z, agent.R)[0])
    else:
        from dot_assign_ros.core.lqt import van_loan
        Phi, Gamma, W = van_loan(F, G, Q_z, agent.R, period)
        n = 2 * d
        P = np.asarray(control.dare(Phi, Gamma, W[:n, :n], W[n:, n:], S=W[:n, n:])[0])
    return 0.5 * (P + P.T)


@pytest.mark.parametrize('period', [None, 0.02])
@pytest.mark.parametrize('name', [DI, QUAD])
def test_same_model_pairs_reproduce_state_tracking_exactly(name, period):
    mod = get_model(name)
    lqt = ContinuousLQT(mod, mod) if period is None else DigitalLQT(mod, mod, period)
    assert lqt.state_tracking and lqt.M is None and lqt.T_z is None
    np.testing.assert_array_equal(lqt.P, legacy_state_tracking(mod, mod, period))
    x, y, g = pair_states(name, name, 5, k=4)
    np.testing.assert_array_equal(lqt.shifted(x, y, g), np.hstack([x - g, y - g]))


@pytest.mark.parametrize('period', [None, 0.02])
def test_output_tracking_with_identity_outputs_equals_state_tracking(period):
    """The general path (other state names, C = I, Q_e = Q) equals the state path to 1e-12."""
    di = get_model(DI)
    renamed = LinearModel(name='di_renamed', A=di.A, B=di.B, Q=di.Q, R=di.R,
                          state_names=('px', 'py', 'pz', 'qx', 'qy', 'qz'),
                          input_names=di.input_names, output_names=WORLD_POSITION_VELOCITY)
    design = (lambda a, t: ContinuousLQT(a, t)) if period is None else (
        lambda a, t: DigitalLQT(a, t, period))
    through_outputs, through_states = design(renamed, di), design(di, di)
    assert not through_outputs.state_tracking and through_states.state_tracking
    x, y, g = pair_states(DI, DI, 6, k=20)
    np.testing.assert_allclose(through_outputs.rest_states(g), g, rtol=0, atol=1e-12 * 1e3)
    C_out = through_outputs.cost_matrix(x, y, g)
    C_state = through_states.cost_matrix(x, y, g)
    np.testing.assert_allclose(C_out, C_state, rtol=1e-12)


# --------------------------------------------------------------------------- free rest state

@pytest.mark.parametrize('design', ['continuous', 'digital'])
def test_cost_does_not_depend_on_the_choice_of_a_free_rest_state(design):
    """A quadcopter hovers at the goal with any yaw ψ̄: the cost is the same for each."""
    quad, di = get_model(QUAD), get_model(DI)
    lqt = ContinuousLQT(quad, di) if design == 'continuous' else DigitalLQT(quad, di, 0.01)
    assert lqt.T_z is not None and lqt.T_z.shape == (18, 17)     # ψ projected out
    x, y, g = pair_states(QUAD, DI, 7, k=10)
    x_bar = lqt.rest_states(g)
    psi = quad.state_names.index('psi')
    base = lqt.pair_costs(x, y, g)
    for yaw in (0.3, -2.0, 40.0):
        other = x_bar.copy()
        other[:, psi] += yaw                       # another rest state with the same output
        assert np.abs(other @ quad.A.T).max() <= 1e-9
        np.testing.assert_allclose(other @ quad.C.T, g @ di.C.T, atol=1e-9)
        z = np.hstack([x - other, y - g])
        np.testing.assert_allclose(np.einsum('ki,ij,kj->k', z, lqt.P, z), base, rtol=1e-12)
        np.testing.assert_allclose(-z @ lqt.K.T, lqt.control(x, y, g), rtol=1e-12,
                                   atol=1e-12 * np.abs(lqt.control(x, y, g)).max())
    # And the agent's own yaw changes nothing either (ψ affects neither cost nor dynamics).
    turned = x.copy()
    turned[:, psi] += 1.7
    np.testing.assert_allclose(lqt.pair_costs(turned, y, g), base, rtol=1e-12)


# --------------------------------------------------------------------------- refusals

def blind_quadcopter():
    """The quadcopter without a weight on its yaw rate: the yaw double integrator is unseen."""
    return dataclasses.replace(get_model(QUAD), name='blind_quad', Q_self=np.zeros((12, 12)))


def spring_mass():
    """ẍ = −x + u per axis: it rests only at the origin, so it cannot hover at a goal."""
    di = get_model(DI)
    A = di.A.copy()
    A[3:, :3] = -np.eye(3)
    return LinearModel(name='spring', A=A, B=di.B, Q=di.Q, R=di.R,
                       state_names=('s1', 's2', 's3', 's4', 's5', 's6'),
                       output_names=WORLD_POSITION_VELOCITY)


@pytest.mark.parametrize('design', [ContinuousLQT, DigitalLQT])
def test_unseen_yaw_mode_is_refused_naming_pair_and_mode(design):
    args = (0.01,) if design is DigitalLQT else ()
    with pytest.raises(TrackingError, match=r"agent model 'blind_quad' → target model "
                       r"'double_integrator' is not detectable: the mode λ = 0 \(agent r\)"):
        design(blind_quadcopter(), get_model(DI), *args)


def test_no_matching_rest_state_is_refused():
    with pytest.raises(TrackingError, match=r"'spring' → target model 'double_integrator': "
                       r'no rest state x̄ of the agent'):
        ContinuousLQT(spring_mass(), get_model(DI))
    # The same agent under the DI's state names takes the state-tracking path: refused too.
    same_names = dataclasses.replace(spring_mass(), state_names=get_model(DI).state_names)
    with pytest.raises(TrackingError, match=r'is no rest state of the agent \(A_a g ≠ 0\)'):
        ContinuousLQT(same_names, get_model(DI))


def test_outputs_of_another_kind_are_refused():
    di = get_model(DI)
    other = dataclasses.replace(di, name='di_xy', state_names=('a', 'b', 'c', 'd', 'e', 'f'),
                                output_names=('a', 'b', 'c', 'd', 'e', 'f'))
    with pytest.raises(TrackingError, match=r"'di_xy' → target model 'quadcopter': the "
                       r'outputs differ \(a,b,c,d,e,f vs x,y,z,vx,vy,vz\)'):
        ContinuousLQT(other, get_model(QUAD))
    assert issubclass(TrackingError, ModelError)


# --------------------------------------------------------------------------- pricing

def mixed_pricing(mode='digital', infeasible='error', blind=False):
    quad = blind_quadcopter() if blind else get_model(QUAD)
    models = {DI: get_model(DI), quad.name: quad}
    return Pricing(models, mode, 0.01, infeasible=infeasible), quad.name


def mixed_swarm(quad_name, n, m, seed):
    rng = np.random.default_rng(seed)
    agent_models = [quad_name if k % 3 == 0 else DI for k in range(n)]
    target_models = [DI if k % 2 else quad_name for k in range(m)]

    def per_class(names, role):
        return {c: paper_states(QUAD if c == quad_name else DI, rng, names.count(c), role)
                for c in dict.fromkeys(names)}
    return (agent_models, per_class(agent_models, 'agent'), target_models,
            per_class(target_models, 'target'), per_class(target_models, 'goal'))


def rows_of(names, per_class, k):
    """Row k of a per-class dict: its class array's row for the k-th entity."""
    c = names[k]
    return per_class[c][names[:k].count(c)]


@pytest.mark.parametrize('mode', ['continuous', 'digital'])
def test_mixed_cost_matrix_blocks_equal_each_pairs_design(mode):
    pricing, quad = mixed_pricing(mode)
    agent_models, x, target_models, y, g = mixed_swarm(quad, 7, 5, seed=2)
    C = pricing.cost_matrix(agent_models, x, target_models, y, g)
    assert C.shape == (7, 5) and np.all(np.isfinite(C)) and np.all(C > 0)
    assert pricing.riccati_solves == 4                   # one per model pair
    for i in range(7):
        for j in range(5):
            lqt = pricing.pair(agent_models[i], target_models[j])
            xi, yj, gj = rows_of(agent_models, x, i), rows_of(target_models, y, j), \
                rows_of(target_models, g, j)
            assert C[i, j] == pytest.approx(lqt.pair_costs(xi[None], yj[None], gj[None])[0],
                                            rel=1e-9)
    result = solve_assignment(C)
    assert len(set(result.agent_to_target)) == 5


def test_mixed_dimensions_need_per_class_arrays():
    pricing, quad = mixed_pricing()
    agent_models, x, target_models, y, g = mixed_swarm(quad, 3, 2, seed=0)
    with pytest.raises(ModelError, match=r'agent_states: models of state dimensions \[6, 12\] '
                       'need one array per model'):
        pricing.cost_matrix(agent_models, np.zeros((3, 6)), target_models, y, g)
    with pytest.raises(ModelError, match=r"target_states has no array for model 'quadcopter'"):
        pricing.cost_matrix(agent_models, x, target_models, {DI: y[DI]}, g)
    bad = dict(x)
    bad[DI] = x[DI][:1]
    with pytest.raises(ModelError, match=r"agent_states\['double_integrator'\] must have "
                       r'shape \(2, 6\), got \(1, 6\)'):
        pricing.cost_matrix(agent_models, bad, target_models, y, g)


def test_refused_pair_raises_by_default_and_is_priced_inf_on_request():
    pricing, quad = mixed_pricing(blind=True)
    agent_models, x, target_models, y, g = mixed_swarm(quad, 6, 6, seed=4)
    with pytest.raises(TrackingError, match="'blind_quad' → target model 'double_integrator'"):
        pricing.cost_matrix(agent_models, x, target_models, y, g)
    pricing, quad = mixed_pricing(blind=True, infeasible='inf')
    C = pricing.cost_matrix(agent_models, x, target_models, y, g)
    blind_rows = [i for i, a in enumerate(agent_models) if a == quad]
    di_cols = [j for j, t in enumerate(target_models) if t == DI]
    assert np.all(np.isposinf(C[np.ix_(blind_rows, di_cols)]))
    finite = np.ones(C.shape, dtype=bool)
    finite[np.ix_(blind_rows, di_cols)] = False
    assert np.all(np.isfinite(C[finite]))
    for backend in ('pot', 'scipy'):
        result = solve_assignment(C, backend=backend)
        assert all(target_models[result.agent_to_target[i]] == quad for i in blind_rows)
        assert np.isfinite(result.objective)
    with pytest.raises(ValueError, match='infeasible must be one of'):
        Pricing(pricing.models, infeasible='ignore')


# --------------------------------------------------------------------------- assignment +inf

def brute_force(C):
    from itertools import permutations
    n, m = C.shape
    best = np.inf
    for perm in permutations(range(m), n):
        best = min(best, C[np.arange(n), list(perm)].sum())
    return best


@pytest.mark.parametrize('backend', ['pot', 'scipy'])
@pytest.mark.parametrize('n,m', [(4, 4), (3, 5), (5, 5)])
def test_assignment_avoids_inf_pairs_and_is_optimal(backend, n, m):
    rng = np.random.default_rng(n * 10 + m)
    for _ in range(20):
        C = rng.uniform(0, 1e6, (n, m))
        C[rng.random((n, m)) < 0.3] = np.inf
        optimum = brute_force(C)
        if not np.isfinite(optimum):
            if not np.isposinf(C).all(axis=1).any():
                with pytest.raises(AssignmentError, match=r'no assignment avoids every \+inf'):
                    solve_assignment(C, backend=backend)
            continue
        result = solve_assignment(C, backend=backend)
        assert result.objective == pytest.approx(optimum, rel=1e-12)


@pytest.mark.parametrize('backend', ['pot', 'scipy'])
def test_agent_with_only_inf_pairs_is_named(backend):
    C = np.ones((3, 3))
    C[2] = np.inf
    with pytest.raises(AssignmentError, match='agent row 2 has no finite cost'):
        solve_assignment(C, backend=backend)


def test_mixed_cost_factors_equal_the_dense_matrix():
    """The low-rank factors (issue 11's sparse solver) hold the same blocks."""
    pricing, quad = mixed_pricing()
    agent_models, x, target_models, y, g = mixed_swarm(quad, 7, 9, seed=8)
    dense = pricing.cost_matrix(agent_models, x, target_models, y, g)
    factors = pricing.cost_factors(agent_models, x, target_models, y, g)
    assert len(factors.blocks) == 4
    np.testing.assert_allclose(factors.dense(), dense, rtol=1e-12)


def test_plan_with_refused_pairs_stays_dense_and_avoids_them():
    """spring → DI has no matching rest state.

    With infeasible='inf' the plan avoids it, on the dense solver even when the sparse one is asked
    for (+inf has no factors).
    """
    from dot_assign_ros.core.planning import make_plan, PlanOptions, PlanSide
    models = {DI: get_model(DI), 'spring': spring_mass()}
    pricing = Pricing(models, 'digital', 0.02, infeasible='inf')
    agent_models = ['spring', DI, DI, 'spring']
    target_models = [DI, 'spring', DI, 'spring']
    rng = np.random.default_rng(5)
    x = paper_states(DI, rng, 4, 'agent')
    y = paper_states(DI, rng, 4, 'target')
    g = paper_states(DI, rng, 4, 'goal')
    g[[1, 3]] = 0.0                                   # the spring rests only at the origin
    assert not pricing.all_trackable(agent_models, target_models)
    with pytest.raises(TrackingError, match="'spring' → target model 'double_integrator'"):
        pricing.cost_factors(agent_models, x, target_models, y, g)
    plan = make_plan(pricing, 'dyn', 0.0, PlanSide(range(4), agent_models, x),
                     PlanSide(range(4), target_models, y, g), PlanOptions('sparse'))
    assert plan.solver == 'pot' and np.isfinite(plan.predicted_cost)
    for agent, target in plan.assignment.items():
        assert not (agent_models[agent] == 'spring' and target_models[target] == DI)
