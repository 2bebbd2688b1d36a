# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

r"""Linear-quadratic tracking (LQT) of a moving target and its exact cost.

Target j runs an LQR regulator to its terminal state :math:`g_j`:
:math:`\dot y = A_T (y - g_j)`, :math:`A_T = A - B K_T`. Agent i tracking it
uses the infinite-horizon LQT policy on the augmented, goal-shifted state

.. math::
    \tilde z = [x - g_j;\ y - g_j],\quad \dot{\tilde z} = F \tilde z + G u,\quad
    F = \mathrm{blkdiag}(A, A_T),\ G = [B; 0],

minimising :math:`\int_0^\infty e^\top Q e + u^\top R u\,dt` with
:math:`e = x - y = H \tilde z`. Every built-in goal is a rest state
(:math:`A g = 0`), so the affine terms vanish: the cost-to-go, which is the
paper's :math:`c_{dyn}` (stage cost minus its steady-state value, here zero),
is :math:`\tilde z_0^\top P \tilde z_0` and the policy is :math:`u = -K \tilde z`.

One Riccati equation is solved per (agent model, target model) pair; the
n × m cost matrix is then a few matrix products.

Two designs share this interface:

* :class:`ContinuousLQT`: CARE, continuous policy (the paper's setting).
* :class:`DigitalLQT`: the sampled-data policy for a controller that runs at
  period h and holds its command (zero-order hold), with the continuous stage
  cost integrated exactly over each interval (Van Loan); its cost is the exact
  continuous cost of the whole ZOH run.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from scipy.linalg import expm

from .models import LinearModel, ModelError


def _control():
    """python-control, imported when a Riccati equation is first solved: it pulls in
    matplotlib and scipy.signal (2 s; 10 s on a loaded machine), which scenario checks and
    a command line that refuses its input should not wait for."""
    import control
    return control


__all__ = [
    'TargetRegulator',
    'ContinuousLQT',
    'DigitalLQT',
    'recommended_control_period',
    'check_goals',
]

#: Control periods (s) documented per built-in model: fast enough that the
#: digital design costs ≈1 % or less above the continuous optimum.
RECOMMENDED_CONTROL_PERIOD = {'double_integrator': 0.02, 'quadcopter': 0.01}


def recommended_control_period(model: LinearModel) -> float:
    """The documented controller period (s) for a model.

    Built-ins use :data:`RECOMMENDED_CONTROL_PERIOD`; other models get a tenth
    of the fastest continuous closed-loop time constant of their LQR.
    """
    if model.name in RECOMMENDED_CONTROL_PERIOD:
        return RECOMMENDED_CONTROL_PERIOD[model.name]
    fastest = np.abs(ContinuousLQT(model, model).closed_loop_poles()).max()
    return float(0.1 / fastest)


def check_goals(model: LinearModel, goals: np.ndarray, field: str = 'target_goals',
                tol: float = 1e-9) -> np.ndarray:
    """Validate (m, d) goal states: finite rest states of ``model`` (A g = 0)."""
    goals = model.check_states(field, goals)
    for j, goal in enumerate(np.atleast_2d(goals)):
        residual = model.equilibrium_residual(goal)
        if residual > tol:
            raise ModelError(
                f'{field}[{j}] = {goal.tolist()} is not a rest state of model '
                f'{model.name!r} (‖A g‖ relative = {residual:.3g}); a goal must satisfy A g = 0')
    return goals


@dataclass(frozen=True)
class TargetRegulator:
    """The LQR regulator a target runs to its terminal state.

    ``K`` (du, d) is the gain, ``A_cl`` = A − B K (d, d) the closed loop.
    """

    model: LinearModel
    K: np.ndarray
    A_cl: np.ndarray

    @classmethod
    def design(cls, model: LinearModel) -> 'TargetRegulator':
        K, _, _ = _control().lqr(model.A, model.B, model.Q, model.R)
        K = np.asarray(K)
        return cls(model=model, K=K, A_cl=model.A - model.B @ K)

    def control(self, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
        """Inputs (k, du) of targets at states (k, d) regulating to goals (k, d)."""
        return -(states - goals) @ self.K.T

    def transition(self, period: float) -> np.ndarray:
        """Exact state transition e^{A_cl h} (d, d) of the autonomous closed loop."""
        return expm(self.A_cl * period)


class _LQTBase:
    """Shared quadratic-form algebra of the continuous and digital designs.

    Subclasses set ``P`` (2d, 2d) and ``K`` (du, 2d) on the shifted
    augmented state ``[x - g; y - g]``.
    """

    agent_model: LinearModel
    target_model: LinearModel
    target: TargetRegulator
    P: np.ndarray
    K: np.ndarray

    def _setup(self, agent_model: LinearModel, target_model: LinearModel):
        if agent_model.state_dim != target_model.state_dim:
            raise ModelError(
                f'agent model {agent_model.name!r} (d={agent_model.state_dim}) cannot track '
                f'target model {target_model.name!r} (d={target_model.state_dim}): '
                'the tracking error x − y needs equal state dimensions')
        self.agent_model = agent_model
        self.target_model = target_model
        self.target = TargetRegulator.design(target_model)
        d = agent_model.state_dim
        self.F = np.block([[agent_model.A, np.zeros((d, d))],
                           [np.zeros((d, d)), self.target.A_cl]])
        self.G = np.vstack([agent_model.B, np.zeros((d, agent_model.input_dim))])
        H = np.hstack([np.eye(d), -np.eye(d)])
        self.Q_z = H.T @ agent_model.Q @ H

    @property
    def state_dim(self) -> int:
        return self.agent_model.state_dim

    def shifted(self, agent_states, target_states, goals) -> np.ndarray:
        """Shifted augmented states (k, 2d) for paired rows of (k, d) inputs."""
        return np.hstack([agent_states - goals, target_states - goals])

    def control(self, agent_states, target_states, goals) -> np.ndarray:
        """Policy inputs (k, du) for paired agent, target and goal rows (k, d)."""
        return -self.shifted(agent_states, target_states, goals) @ self.K.T

    def pair_costs(self, agent_states, target_states, goals) -> np.ndarray:
        """Cost-to-go (k,) of paired rows: z̃ᵀ P z̃."""
        z = self.shifted(agent_states, target_states, goals)
        return np.einsum('ki,ij,kj->k', z, self.P, z)

    def cost_factors(self, agent_states: np.ndarray, target_states: np.ndarray,
                     goals: np.ndarray):
        r"""The low-rank factors of the cost matrix: C = a 1ᵀ + 1 bᵀ + X Wᵀ.

        Expanding :math:`\tilde z_{ij}^\top P \tilde z_{ij}` separates it into a
        term in i, a term in j and one product :math:`x_i^\top w_j`. States are
        first centred on the mean goal, which cuts the cancellation between the
        three terms.

        Parameters
        ----------
        agent_states : array (n, d)
        target_states, goals : array (m, d)

        Returns
        -------
        a : array (n,)
        b : array (m,)
        X : array (n, d)
            Agent states shifted by the mean goal.
        W : array (m, d)
            Target factors.
        """
        d = self.state_dim
        centre = goals.mean(axis=0)
        X = agent_states - centre
        Y = target_states - centre
        Gc = goals - centre
        P11, P12, P22 = self.P[:d, :d], self.P[:d, d:], self.P[d:, d:]
        Yt = Y - Gc
        W = 2.0 * (Yt @ P12.T - Gc @ P11)                      # (m, d)
        a = np.einsum('ni,ij,nj->n', X, P11, X)
        b = (np.einsum('mi,ij,mj->m', Gc, P11, Gc)
             - 2.0 * np.einsum('mi,ij,mj->m', Gc, P12, Yt)
             + np.einsum('mi,ij,mj->m', Yt, P22, Yt))
        return a, b, X, W

    def cost_matrix(self, agent_states: np.ndarray, target_states: np.ndarray,
                    goals: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The n × m matrix of exact tracking costs, ``C[i, j]`` = cost of i tracking j.

        One (n, d) × (d, m) GEMM of the factors of :meth:`cost_factors`.

        Parameters
        ----------
        agent_states : array (n, d)
        target_states, goals : array (m, d)
        out : array (n, m), optional
            Written in place (saves one n·m allocation for large swarms).
        """
        a, b, X, W = self.cost_factors(agent_states, target_states, goals)
        C = np.matmul(X, W.T, out=out)
        C += a[:, None]
        C += b[None, :]
        return C

    def closed_loop_poles(self) -> np.ndarray:
        """Continuous poles of the agent's tracking closed loop F − G K (2d,)."""
        return np.linalg.eigvals(self.F - self.G @ self.K)


class ContinuousLQT(_LQTBase):
    """Continuous infinite-horizon LQT: CARE on (F, G, HᵀQH, R)."""

    mode = 'continuous'

    def __init__(self, agent_model: LinearModel, target_model: LinearModel):
        self._setup(agent_model, target_model)
        P, _, K = _control().care(self.F, self.G, self.Q_z, agent_model.R)
        self.P = np.asarray(P)
        self.P = 0.5 * (self.P + self.P.T)
        self.K = np.asarray(K)

    def stage_cost(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Instantaneous cost e'Qe + u'Ru (k,) for z̃ (k, 2d) and u (k, du)."""
        return (np.einsum('ki,ij,kj->k', z, self.Q_z, z)
                + np.einsum('ki,ij,kj->k', u, self.agent_model.R, u))


class DigitalLQT(_LQTBase):
    """Sampled-data LQT at period h with zero-order hold, exact in continuous cost.

    Van Loan: with Ā = [[F, G], [0, 0]] and Q̄ = blkdiag(Q_z, R),
    expm([[−Āᵀ, Q̄], [0, Ā]] h) gives the discretization Φ̄ = E₂₂ and the
    interval cost weight W = Φ̄ᵀ E₁₂ = [[Q₁, N₁], [N₁ᵀ, R₁]]. P solves the DARE
    with cross term N₁ and K = (R₁ + ΓᵀPΓ)⁻¹(ΓᵀPΦ + N₁ᵀ).

    Attributes
    ----------
    period : float
        Controller period h (s).
    Phi, Gamma : arrays (2d, 2d), (2d, du)
        Exact ZOH discretization of (F, G).
    W : array (2d + du, 2d + du)
        ∫₀ʰ stage cost weight: interval cost = [z̃; u]ᵀ W [z̃; u].
    """

    mode = 'digital'

    def __init__(self, agent_model: LinearModel, target_model: LinearModel, period: float):
        if not (isinstance(period, (int, float)) and math.isfinite(period) and period > 0):
            raise ModelError(f'control_period must be a finite number > 0 s, got {period!r}')
        self._setup(agent_model, target_model)
        self.period = float(period)
        self.Phi, self.Gamma, self.W = van_loan(self.F, self.G, self.Q_z, agent_model.R,
                                                self.period)
        n = self.F.shape[0]
        Q1, N1, R1 = self.W[:n, :n], self.W[:n, n:], self.W[n:, n:]
        P, _, K = _control().dare(self.Phi, self.Gamma, Q1, R1, S=N1)
        self.P = np.asarray(P)
        self.P = 0.5 * (self.P + self.P.T)
        self.K = np.asarray(K)
        radius = np.abs(np.linalg.eigvals(self.Phi - self.Gamma @ self.K)).max()
        if not radius < 1.0:
            raise ModelError(f'the digital LQT of {agent_model.name!r} at control_period '
                             f'{period} s is unstable (spectral radius {radius:.4f})')
        self.spectral_radius = float(radius)

    def interval_cost(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Exact ∫ over one period of e'Qe + u'Ru (k,), from z̃ (k, 2d) held u (k, du)."""
        w = np.hstack([z, u])
        return np.einsum('ki,ij,kj->k', w, self.W, w)


def van_loan(F: np.ndarray, G: np.ndarray, Q: np.ndarray, R: np.ndarray, period: float):
    """ZOH discretization and exact interval cost weight (Van Loan 1978).

    Returns ``Phi`` (n, n), ``Gamma`` (n, du) and ``W`` (n + du, n + du) with
    ∫₀ʰ (zᵀQz + uᵀRu) dt = [z₀; u]ᵀ W [z₀; u] for u held constant.
    """
    n, du = G.shape
    nb = n + du
    A_bar = np.zeros((nb, nb))
    A_bar[:n, :n] = F
    A_bar[:n, n:] = G
    Q_bar = np.zeros((nb, nb))
    Q_bar[:n, :n] = Q
    Q_bar[n:, n:] = R
    M = np.block([[-A_bar.T, Q_bar], [np.zeros((nb, nb)), A_bar]]) * period
    E = expm(M)
    Phi_bar = E[nb:, nb:]
    W = Phi_bar.T @ E[:nb, nb:]
    W = 0.5 * (W + W.T)
    return Phi_bar[:n, :n], Phi_bar[:n, n:], W


def zoh_discretize(model: LinearModel, period: float):
    """Exact ZOH step of one model: x⁺ = Φ x + Γ u. Returns Φ (d, d), Γ (d, du)."""
    d, du = model.state_dim, model.input_dim
    M = np.zeros((d + du, d + du))
    M[:d, :d] = model.A
    M[:d, d:] = model.B
    E = expm(M * period)
    return E[:d, :d], E[:d, d:]
