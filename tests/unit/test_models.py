# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Built-in models against the paper, and the refusals of malformed models."""

from dot_assign_ros.core.models import (BUILTIN_MODELS, double_integrator, get_model,
                                        is_detectable, is_stabilizable, linearized_quadcopter,
                                        LinearModel, model_from_dict, model_to_dict, ModelError)
import numpy as np
import pytest

QUAD_STATES = ('x', 'y', 'z', 'psi', 'theta', 'phi', 'u', 'v', 'w', 'p', 'q', 'r')
QUAD_INPUTS = ('f_t', 'tau_x', 'tau_y', 'tau_z')


def test_double_integrator_matches_the_paper():
    m = double_integrator()
    assert m.name == 'double_integrator'
    assert m.A.shape == (6, 6) and m.B.shape == (6, 3)
    # ẋ_j = x_{j+3} (j = 1..3), ẋ_j = u_{j−3} (j = 4..6).
    A = np.zeros((6, 6))
    B = np.zeros((6, 3))
    for j in range(3):
        A[j, j + 3] = 1.0
        B[j + 3, j] = 1.0
    np.testing.assert_array_equal(m.A, A)
    np.testing.assert_array_equal(m.B, B)
    np.testing.assert_array_equal(m.Q, np.diag([1e3, 1e3, 1e3, 0, 0, 0]))
    np.testing.assert_array_equal(m.R, np.eye(3))
    assert m.position_indices == (0, 1, 2)
    assert (m.state_dim, m.input_dim) == (6, 3)


def test_quadcopter_matches_the_paper():
    mass, Ixx, Iyy, g = 0.1, 0.00062, 0.00113, 9.81
    Izz = 0.9 * (Ixx + Iyy)
    m = linearized_quadcopter()
    assert m.name == 'quadcopter'
    assert m.state_names == QUAD_STATES
    assert m.input_names == QUAD_INPUTS
    assert m.A.shape == (12, 12) and m.B.shape == (12, 4)
    # The paper's equations, written by state and input name (wind d = 0).
    dynamics = {'x': {'u': 1.0}, 'y': {'v': 1.0}, 'z': {'w': 1.0},
                'psi': {'r': 1.0}, 'theta': {'q': 1.0}, 'phi': {'p': 1.0},
                'u': {'theta': -g}, 'v': {'phi': g}, 'w': {'f_t': -1.0 / mass},
                'p': {'tau_x': 1.0 / Ixx}, 'q': {'tau_y': 1.0 / Iyy}, 'r': {'tau_z': 1.0 / Izz}}
    A = np.zeros((12, 12))
    B = np.zeros((12, 4))
    for row, terms in dynamics.items():
        for name, coefficient in terms.items():
            if name in QUAD_STATES:
                A[QUAD_STATES.index(row), QUAD_STATES.index(name)] = coefficient
            else:
                B[QUAD_STATES.index(row), QUAD_INPUTS.index(name)] = coefficient
    np.testing.assert_allclose(m.A, A, rtol=1e-15, atol=0)
    np.testing.assert_allclose(m.B, B, rtol=1e-15, atol=0)
    assert m.B[11, 3] == pytest.approx(1 / 0.001575, rel=1e-12)
    np.testing.assert_array_equal(m.Q, np.diag([1e3] * 6 + [0.0] * 6))
    np.testing.assert_array_equal(m.R, np.eye(4))
    assert m.position_indices == (0, 1, 2)


@pytest.mark.parametrize('name', sorted(BUILTIN_MODELS))
def test_builtins_are_stabilizable_detectable_and_read_only(name):
    m = get_model(name)
    assert is_stabilizable(m.A, m.B)
    assert is_detectable(m.A, m.Q)
    with pytest.raises(ValueError):
        m.A[0, 0] = 1.0
    state = np.arange(m.state_dim, dtype=float)
    np.testing.assert_array_equal(m.positions(state), [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(m.positions(np.stack([state, state + 1])),
                                  [[0.0, 1.0, 2.0], [1.0, 2.0, 3.0]])


def test_unknown_builtin_is_named():
    with pytest.raises(ModelError, match="'bicycle'"):
        get_model('bicycle')


def _small(**overrides):
    """A valid 3-state model (positions 0..2) to break one field at a time."""
    fields = dict(name='toy', A=np.diag([-1.0, -2.0, -3.0]), B=np.eye(3), Q=np.eye(3),
                  R=np.eye(3))
    fields.update(overrides)
    return LinearModel(**fields)


def test_small_model_is_valid():
    assert _small().state_dim == 3


@pytest.mark.parametrize('overrides,message', [
    # An unstable mode (λ = 1 on x0) that no input reaches.
    (dict(A=[[1.0, 0, 0], [0, 0, 1.0], [0, 0, 0]], B=[[0.0], [0.0], [1.0]], R=[[1.0]]),
     'not stabilizable'),
    # A marginal mode (λ = 0) that no input reaches is not stabilizable either.
    (dict(A=np.zeros((3, 3)), B=[[1.0, 0], [0, 1.0], [0, 0]], R=np.eye(2)),
     'not stabilizable'),
    # An unstable mode that the weight never sees.
    (dict(A=[[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]], Q=np.diag([0.0, 1.0, 1.0])),
     'not detectable'),
    (dict(A=[[np.nan, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]), r'toy\.A contains NaN'),
    (dict(B=[[np.inf, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]), r'toy\.B contains NaN or inf'),
    (dict(Q=np.diag([1.0, np.nan, 1.0])), r'toy\.Q contains NaN'),
    (dict(A=np.zeros((3, 4))), r'toy\.A must be square'),
    (dict(A=np.zeros(3)), r'toy\.A must be a 2-D matrix'),
    (dict(B=np.eye(4)), r'toy\.B must have 3 rows'),
    (dict(Q=np.eye(4)), r'toy\.Q must have shape \(3, 3\)'),
    (dict(R=np.eye(2)), r'toy\.R must have shape \(3, 3\)'),
    (dict(Q=np.diag([1.0, 1.0, -1.0])), r'toy\.Q must be positive semi-definite'),
    (dict(Q=[[1.0, 2.0, 0], [0, 1.0, 0], [0, 0, 1.0]]), r'toy\.Q must be symmetric'),
    (dict(R=np.diag([1.0, 1.0, 0.0])), r'toy\.R must be positive definite'),
    (dict(R=np.diag([1.0, -1.0, 1.0])), r'toy\.R must be positive definite'),
    (dict(R=[[1.0, 0.5, 0], [0, 1.0, 0], [0, 0, 1.0]]), r'toy\.R must be symmetric'),
    (dict(position_indices=(0, 1, 3)), 'position_indices'),
    (dict(position_indices=(0, 1)), 'position_indices'),
    (dict(state_names=('a', 'b')), 'state_names must have 3'),
    (dict(name=''), 'name must be a non-empty string'),
    (dict(C=np.eye(3)[:2], output_names=('a', 'b', 'c')),
     r'toy\.output_names must have 2 names \(rows of C\), got 3'),
    (dict(C=np.zeros((2, 4))), r'toy\.C must have shape \(p, 3\) with p ≥ 1, got \(2, 4\)'),
    (dict(C=np.zeros((0, 3))), r'toy\.C must have shape \(p, 3\)'),
    (dict(C=[[np.nan, 0, 0]]), r'toy\.C contains NaN'),
    (dict(C=np.eye(3)[:2], Q_e=np.eye(3)), r'toy\.Q_e must have shape \(2, 2\)'),
    (dict(Q_e=np.diag([1.0, -1.0, 1.0])), r'toy\.Q_e must be positive semi-definite'),
    (dict(Q_self=[[0, 1.0, 0], [0, 0, 0], [0, 0, 0]]), r'toy\.Q_self must be symmetric'),
    (dict(Q_self=np.eye(2)), r'toy\.Q_self must have shape \(3, 3\)'),
])
def test_bad_model_is_refused_with_the_problem_named(overrides, message):
    with pytest.raises(ModelError, match=message):
        _small(**overrides)


def test_velocity_only_weight_on_a_double_integrator_is_not_detectable():
    """Positions are marginal modes (λ = 0): an unweighted position is not detectable."""
    with pytest.raises(ModelError, match="'blind' is not detectable"):
        model_from_dict('blind', {'base': 'double_integrator',
                                  'Q': np.diag([0, 0, 0, 1.0, 1.0, 1.0]).tolist()})


def test_pbh_tests_directly():
    A = np.array([[1.0, 0.0], [0.0, -1.0]])
    assert not is_stabilizable(A, np.array([[0.0], [1.0]]))
    assert is_stabilizable(A, np.array([[1.0], [0.0]]))
    assert not is_detectable(A, np.diag([0.0, 1.0]))
    assert is_detectable(A, np.diag([1.0, 0.0]))


def test_model_from_dict_overrides_a_base():
    heavy = model_from_dict('di_heavy', {'base': 'double_integrator',
                                         'R': [[10, 0, 0], [0, 10, 0], [0, 0, 10]]})
    base = double_integrator()
    assert heavy.name == 'di_heavy'
    np.testing.assert_array_equal(heavy.A, base.A)
    np.testing.assert_array_equal(heavy.B, base.B)
    np.testing.assert_array_equal(heavy.Q, base.Q)
    np.testing.assert_array_equal(heavy.R, 10 * np.eye(3))
    assert heavy.state_names == base.state_names


def test_model_dict_round_trip():
    heavy = model_from_dict('di_heavy', {'base': 'double_integrator',
                                         'R': (10 * np.eye(3)).tolist()})
    spec = model_to_dict(heavy)
    assert isinstance(spec, dict)
    back = model_from_dict('di_heavy', spec)
    for key in 'ABQR':
        np.testing.assert_array_equal(getattr(back, key), getattr(heavy, key))
    assert back.position_indices == heavy.position_indices
    assert back.state_names == heavy.state_names
    assert back.input_names == heavy.input_names
    # Built-ins serialize to their name, and a renamed built-in keeps its matrices.
    assert model_to_dict(get_model('quadcopter')) == 'quadcopter'
    alias = model_from_dict('quad_b', 'quadcopter')
    assert alias.name == 'quad_b'
    np.testing.assert_array_equal(alias.B, get_model('quadcopter').B)
    # A built-in name with altered weights must not serialize to the bare name.
    tweaked = model_from_dict('double_integrator', {'base': 'double_integrator',
                                                    'R': (2 * np.eye(3)).tolist()})
    assert isinstance(model_to_dict(tweaked), dict)


def test_output_defaults_and_builtin_outputs():
    toy = _small()
    np.testing.assert_array_equal(toy.C, np.eye(3))
    np.testing.assert_array_equal(toy.Q_e, toy.Q)
    np.testing.assert_array_equal(toy.Q_self, np.zeros((3, 3)))
    assert toy.output_names == toy.state_names
    assert _small(C=np.eye(3)[:1]).output_names == ('y0',)
    di, quad = double_integrator(), linearized_quadcopter()
    assert di.output_names == quad.output_names == ('x', 'y', 'z', 'vx', 'vy', 'vz')
    np.testing.assert_array_equal(di.C, np.eye(6))
    # The quadcopter's outputs are the rows x y z u v w: world position and velocity,
    # since its linearization has ẋ = u, ẏ = v, ż = w.
    state = np.arange(12, dtype=float)
    np.testing.assert_array_equal(quad.C @ state, [0, 1, 2, 6, 7, 8])
    np.testing.assert_array_equal(quad.C[3:] @ state, (quad.A @ state)[:3])
    np.testing.assert_array_equal(quad.Q_e, np.diag([1e3] * 3 + [0.0] * 3))
    assert np.flatnonzero(np.diag(quad.Q_self)).tolist() == [QUAD_STATES.index('r')]
    for m in (di, quad):
        for value in (m.C, m.Q_e, m.Q_self):
            with pytest.raises(ValueError):
                value[0, 0] = 1.0


def test_output_fields_round_trip_through_a_dict():
    spec = {'A': np.diag([-1.0, -2.0]).tolist(), 'B': np.eye(2).tolist(),
            'Q': np.eye(2).tolist(), 'R': np.eye(2).tolist(), 'position_indices': [0, 1, 1],
            'C': [[1.0, 0.0]], 'Q_e': [[5.0]], 'Q_self': np.diag([0.0, 2.0]).tolist(),
            'output_names': ['x']}
    model = model_from_dict('pair', spec)
    back = model_to_dict(model)
    assert back['C'] == [[1.0, 0.0]] and back['Q_e'] == [[5.0]]
    assert back['Q_self'] == [[0.0, 0.0], [0.0, 2.0]] and back['output_names'] == ['x']
    again = model_from_dict('pair', back)
    for key in ('C', 'Q_e', 'Q_self'):
        np.testing.assert_array_equal(getattr(again, key), getattr(model, key))
    # Defaults are not written out, and a based model keeps its base's outputs.
    assert not {'C', 'Q_e', 'Q_self', 'output_names'} & set(model_to_dict(_small()))
    heavy_quad = model_from_dict('quad_heavy', {'base': 'quadcopter', 'R': np.eye(4) * 2})
    np.testing.assert_array_equal(heavy_quad.C, linearized_quadcopter().C)
    assert heavy_quad.output_names == linearized_quadcopter().output_names
    tweaked = model_from_dict('quadcopter', {'base': 'quadcopter', 'Q_self': np.zeros((12, 12))})
    assert isinstance(model_to_dict(tweaked), dict)


@pytest.mark.parametrize('spec,message', [
    ({'base': 'double_integrator', 'S': [[1.0]]}, r"unknown fields \['S'\]"),
    ({'A': [[0.0]], 'B': [[1.0]]}, r"missing \['Q', 'R'\]"),
    ({'base': 'unicycle'}, "'unicycle'"),
    (42, 'must be a built-in name or a mapping'),
])
def test_model_from_dict_refusals(spec, message):
    with pytest.raises(ModelError, match=message):
        model_from_dict('m', spec)


def test_check_states_names_the_bad_entry():
    di = double_integrator()
    states = np.zeros((3, 6))
    states[2, 4] = np.inf
    with pytest.raises(ModelError, match=r'agent_states\[2, 4\] is inf'):
        di.check_states('agent_states', states)
    with pytest.raises(ModelError, match=r'shape \(k, 6\)'):
        di.check_states('agent_states', np.zeros((3, 5)))


def test_equilibrium_residual():
    di = double_integrator()
    rest = np.array([5.0, -3.0, 2.0, 0.0, 0.0, 0.0])
    assert di.equilibrium_residual(rest) == 0.0
    moving = rest.copy()
    moving[3] = 1.0
    assert di.equilibrium_residual(moving) > 1e-3
