# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

r"""Linear-quadratic tracking (LQT) of a moving target and its exact cost.

Target j runs an LQR regulator to its terminal state :math:`g_j`:
:math:`\dot y = A_T (y - g_j)`, :math:`A_T = A - B K_T`. Agent i tracking it
uses the infinite-horizon LQT policy on the augmented, goal-shifted state

.. math::
    \tilde z = [x - \bar x_j;\ y - g_j],\quad \dot{\tilde z} = F \tilde z + G u,\quad
    F = \mathrm{blkdiag}(A_a, A_T),\ G = [B_a; 0],

minimising :math:`\int_0^\infty e^\top Q_e e + \tilde x^\top Q_{self} \tilde x
+ u^\top R u\,dt` with the output error :math:`e = C_a x - C_t y`, i.e.
:math:`Q_z = [C_a, -C_t]^\top Q_e [C_a, -C_t] + \mathrm{blkdiag}(Q_{self}, 0)`.

* Same state vector (agent and target models name the same states): C_a = C_t = I,
  Q_e = the agent's Q, Q_self = 0 and :math:`\bar x = g` — state tracking,
  computed exactly as before output tracking existed.
* Otherwise the models' tracked outputs (``C``, ``output_names``; for the built-ins
  world position and velocity) are matched by name, and :math:`\bar x = M g` is the
  agent's rest state (:math:`A_a \bar x = 0`) whose output is the goal's,
  :math:`C_a \bar x = C_t g` (hover at the goal for the quadcopter).

Every goal is a rest state (:math:`A_T g = 0`), so with the shift
:math:`e = C_a \tilde x - C_t \tilde y` exactly and the affine terms vanish: the
cost-to-go, which is the paper's :math:`c_{dyn}` (stage cost minus its steady-state
value, here zero), is :math:`\tilde z_0^\top P \tilde z_0` and the policy is
:math:`u = -K \tilde z`. Directions in which :math:`\bar x` is free (rest states
the cost cannot see, e.g. the quadcopter's yaw) are projected out before the Riccati
solve, so P does not see them and the cost does not depend on the choice. A pair
whose agent cannot track the target (outputs that differ, no matching rest state,
a mode of the augmented system that is not stabilizable or that the cost cannot
see and is not stable) raises :class:`TrackingError` naming the pair and the reason.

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
from scipy.linalg import expm, null_space
from scipy.optimize import brentq

from .models import _format_eigenvalue, _uncontrollable_mode, LinearModel, ModelError


def _control():
    """python-control, imported when a Riccati equation is first solved.

    It pulls in matplotlib and scipy.signal (2 s; 10 s on a loaded machine), which
    scenario checks and a command line that refuses its input should not wait for.
    """
    import control
    return control


__all__ = [
    'TrackingError',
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


class TrackingError(ModelError):
    """An agent model cannot track a target model (the message names the pair and why)."""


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

    Subclasses set ``P`` (d_a + d_t, d_a + d_t) and ``K`` (du, d_a + d_t) on the
    shifted augmented state ``[x − x̄; y − g]``.

    Attributes
    ----------
    M : array (d_a, d_t) or None
        Rest-state map x̄ = M g; None for state tracking (x̄ = g).
    T_z : array (d_a + d_t, r) or None
        Orthonormal basis the Riccati equation is solved in (the free rest-state
        directions of the agent projected out); None when nothing is projected out.
    """

    agent_model: LinearModel
    target_model: LinearModel
    target: TargetRegulator
    P: np.ndarray
    K: np.ndarray

    def _setup(self, agent_model: LinearModel, target_model: LinearModel):
        self.agent_model = agent_model
        self.target_model = target_model
        self.pair_name = f'agent model {agent_model.name!r} → target model {target_model.name!r}'
        self.target = TargetRegulator.design(target_model)
        da, dt = agent_model.state_dim, target_model.state_dim
        self.F = np.block([[agent_model.A, np.zeros((da, dt))],
                           [np.zeros((dt, da)), self.target.A_cl]])
        self.G = np.vstack([agent_model.B, np.zeros((dt, agent_model.input_dim))])
        self.state_tracking = agent_model.state_names == target_model.state_names
        if self.state_tracking:
            H = np.hstack([np.eye(da), -np.eye(dt)])
            self.Q_z = H.T @ agent_model.Q @ H
            self.M = None
            self._check_shared_rest_states()
        else:
            if agent_model.output_names != target_model.output_names:
                raise TrackingError(
                    f'{self.pair_name}: the outputs differ ({",".join(agent_model.output_names)}'
                    f' vs {",".join(target_model.output_names)}); output tracking needs both '
                    'models to name the same outputs (C, output_names)')
            H = np.hstack([agent_model.C, -target_model.C])
            self.Q_z = H.T @ agent_model.Q_e @ H
            self.Q_z[:da, :da] += agent_model.Q_self
            self.M = self._rest_state_map()
        self.T_z = self._reduction()
        self._check_trackable()

    def _check_shared_rest_states(self):
        """Every target rest state g must be a rest state of the agent too (A_a g = 0).

        State tracking shifts the agent by g; otherwise the affine term would be lost.
        """
        a, t = self.agent_model, self.target_model
        goals = null_space(t.A)
        residual = a.A @ goals
        if goals.size and np.abs(residual).max() > 1e-9 * max(1.0, np.abs(a.A).max()):
            column = int(np.argmax(np.abs(residual).max(axis=0)))
            direction = ', '.join(f'{name}={value:.3g}' for name, value in
                                  zip(t.state_names, goals[:, column]) if abs(value) > 1e-9)
            raise TrackingError(f'{self.pair_name}: the target rest state direction '
                                f'({direction}) is no rest state of the agent (A_a g ≠ 0)')

    def _rest_state_map(self) -> np.ndarray:
        """M (d_a, d_t) with A_a M g = 0 and C_a M g = C_t g for every rest state g."""
        a, t = self.agent_model, self.target_model
        goals = null_space(t.A)                              # (d_t, k) rest states of t
        if goals.shape[1] == 0:                              # t rests only at the origin
            return np.zeros((a.state_dim, t.state_dim))
        lhs = np.vstack([a.A, a.C])
        rhs = np.vstack([np.zeros((a.state_dim, goals.shape[1])), t.C @ goals])
        X = np.linalg.lstsq(lhs, rhs, rcond=None)[0]
        residual = lhs @ X - rhs
        scale = max(1.0, np.abs(lhs).max()) * max(1.0, np.abs(X).max())
        bad = np.abs(residual) > 1e-9 * scale
        if bad.any():
            row, column = np.argwhere(bad)[0]
            direction = ', '.join(f'{name}={value:.3g}' for name, value in
                                  zip(t.state_names, goals[:, column]) if abs(value) > 1e-9)
            what = (f'rest (row {a.state_names[row]} of A_a x̄ ≠ 0)' if row < a.state_dim
                    else f'output {a.output_names[row - a.state_dim]}')
            raise TrackingError(
                f'{self.pair_name}: no rest state x̄ of the agent (A_a x̄ = 0) has the output '
                f'of the target goal direction ({direction}); the {what} cannot match')
        return X @ goals.T

    def _reduction(self):
        """Orthonormal T_z projecting out the agent's free rest directions, or None.

        A direction δ with A_a δ = 0 that the cost does not see moves x̄ without changing
        the stage cost or the rest of the dynamics; the CARE has no stabilizing solution
        along it, and the optimal cost does not depend on it.
        """
        da = self.agent_model.state_dim
        free = null_space(np.vstack([self.agent_model.A, self.Q_z[:da, :da]]))
        if free.shape[1] == 0:
            return None
        T = null_space(free.T)
        dt = self.target_model.state_dim
        T_z = np.zeros((da + dt, T.shape[1] + dt))
        T_z[:da, :T.shape[1]] = T
        T_z[da:, T.shape[1]:] = np.eye(dt)
        return T_z

    def _reduced(self, matrix: np.ndarray, sides: str = 'both') -> np.ndarray:
        if self.T_z is None:
            return matrix
        return self.T_z.T @ matrix @ self.T_z if sides == 'both' else self.T_z.T @ matrix

    def _lifted(self, P_r: np.ndarray, K_r: np.ndarray):
        if self.T_z is None:
            return P_r, K_r
        return self.T_z @ P_r @ self.T_z.T, K_r @ self.T_z.T

    def _mode_name(self, vector: np.ndarray) -> str:
        full = vector if self.T_z is None else self.T_z @ vector
        names = ([f'agent {n}' for n in self.agent_model.state_names]
                 + [f'target {n}' for n in self.target_model.state_names])
        weights = np.abs(full)
        order = [i for i in np.argsort(-weights) if weights[i] > 0.1 * weights.max()]
        return ', '.join(names[i] for i in order[:4])

    def _check_trackable(self):
        """Refuse a pair whose Riccati solution would not be the optimal cost."""
        F, G, Q = self._reduced(self.F), self._reduced(self.G, 'left'), self._reduced(self.Q_z)
        shifted = (lambda lam: F - lam * np.eye(len(F)))
        lam = _uncontrollable_mode(F, G)
        if lam is not None:      # a left eigenvector wᴴ [F − λI, G] = 0
            vector = np.linalg.svd(np.hstack([shifted(lam), G]).conj().T)[2][-1]
            raise TrackingError(
                f'{self.pair_name} is not stabilizable: the mode λ = {_format_eigenvalue(lam)}'
                f' ({self._mode_name(vector)}) has Re(λ) ≥ 0 and u cannot reach it')
        lam = _uncontrollable_mode(F.T, Q.T)
        if lam is not None:      # a right eigenvector [F − λI; Q] v = 0
            vector = np.linalg.svd(np.vstack([shifted(lam), Q]))[2][-1]
            raise TrackingError(
                f'{self.pair_name} is not detectable: the mode λ = {_format_eigenvalue(lam)}'
                f' ({self._mode_name(vector)}) has Re(λ) ≥ 0 and the cost cannot see it')

    @property
    def state_dim(self) -> int:
        return self.agent_model.state_dim

    def rest_states(self, goals) -> np.ndarray:
        """The agent's rest states x̄ (k, d_a) matching goals (k, d_t): x̄ = M g."""
        return goals if self.M is None else goals @ self.M.T

    def shifted(self, agent_states, target_states, goals) -> np.ndarray:
        """Shifted augmented states (k, d_a + d_t) for paired rows (k, d_a), (k, d_t)."""
        # concatenate, not hstack: the same array without hstack's per-call overhead (the
        # world calls this every step).
        return np.concatenate([agent_states - self.rest_states(goals), target_states - goals],
                              axis=-1)

    def control(self, agent_states, target_states, goals) -> np.ndarray:
        """Policy inputs (k, du) for paired agent (k, d_a), target and goal rows (k, d_t)."""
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
        agent_states : array (n, d_a)
        target_states, goals : array (m, d_t)

        Returns
        -------
        a : array (n,)
        b : array (m,)
        X : array (n, d_a)
            Agent states shifted by the rest state of the mean goal.
        W : array (m, d_a)
            Target factors.
        """
        d = self.state_dim
        centre = goals.mean(axis=0)
        X = agent_states - self.rest_states(centre)
        Y = target_states - centre
        Gc = goals - centre
        Ga = self.rest_states(Gc)                              # x̄_j − x̄(centre), (m, d_a)
        P11, P12, P22 = self.P[:d, :d], self.P[:d, d:], self.P[d:, d:]
        Yt = Y - Gc
        W = 2.0 * (Yt @ P12.T - Ga @ P11)                      # (m, d_a)
        a = np.einsum('ni,ij,nj->n', X, P11, X)
        b = (np.einsum('mi,ij,mj->m', Ga, P11, Ga)
             - 2.0 * np.einsum('mi,ij,mj->m', Ga, P12, Yt)
             + np.einsum('mi,ij,mj->m', Yt, P22, Yt))
        return a, b, X, W

    def cost_matrix(self, agent_states: np.ndarray, target_states: np.ndarray,
                    goals: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The n × m matrix of exact tracking costs, ``C[i, j]`` = cost of i tracking j.

        One (n, d_a) × (d_a, m) GEMM of the factors of :meth:`cost_factors`.

        Parameters
        ----------
        agent_states : array (n, d_a)
        target_states, goals : array (m, d_t)
        out : array (n, m), optional
            Written in place (saves one n·m allocation for large swarms).
        """
        a, b, X, W = self.cost_factors(agent_states, target_states, goals)
        C = np.matmul(X, W.T, out=out)
        C += a[:, None]
        C += b[None, :]
        return C

    def closed_loop_poles(self) -> np.ndarray:
        """Continuous poles of the tracking closed loop F − G K, free rest directions left out.

        Each free rest direction has one pole 0, which the cost does not see.
        """
        return np.linalg.eigvals(self._reduced(self.F - self.G @ self.K))


class ContinuousLQT(_LQTBase):
    """Continuous infinite-horizon LQT: CARE on (F, G, Q_z, R)."""

    mode = 'continuous'

    def __init__(self, agent_model: LinearModel, target_model: LinearModel):
        self._setup(agent_model, target_model)
        P, _, K = _control().care(self._reduced(self.F), self._reduced(self.G, 'left'),
                                  self._reduced(self.Q_z), agent_model.R)
        P = np.asarray(P)
        self.P, self.K = self._lifted(0.5 * (P + P.T), np.asarray(K))

    def stage_cost(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Instantaneous cost e'Qe + u'Ru (k,) for z̃ (k, d_a + d_t) and u (k, du)."""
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
    Phi, Gamma : arrays (n, n), (n, du), n = d_a + d_t
        Exact ZOH discretization of (F, G).
    W : array (n + du, n + du)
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
        # The free rest directions are invariant under Φ and cost nothing over an
        # interval, so the DARE is solved in the reduced basis like the CARE.
        Phi, Gamma = self._reduced(self.Phi), self._reduced(self.Gamma, 'left')
        P, _, K = _control().dare(Phi, Gamma, self._reduced(Q1), R1,
                                  S=self._reduced(N1, 'left'))
        P, K = np.asarray(P), np.asarray(K)
        radius = np.abs(np.linalg.eigvals(Phi - Gamma @ K)).max()
        self.P, self.K = self._lifted(0.5 * (P + P.T), K)
        if not radius < 1.0:
            raise ModelError(f'the digital LQT of {self.pair_name} at control_period '
                             f'{period} s is unstable (spectral radius {radius:.4f})')
        self.spectral_radius = float(radius)
        self._delay_margin = None

    def interval_cost(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Exact ∫ over one period of e'Qe + u'Ru (k,), from z̃ (k, d_a + d_t) held u (k, du)."""
        w = np.concatenate([z, u], axis=-1)
        return np.einsum('ki,ij,kj->k', w, self.W, w)

    def delayed_spectral_radius(self, delay: float) -> float:
        """Spectral radius of the closed loop when each command acts ``delay`` s late.

        The policy computes u_k from z̃ at t_k = k h, but the plant holds it over
        [t_k + δ, t_{k+1} + δ). With δ = m h + f (0 ≤ f < h) the exact sampled loop is
        z̃_{k+1} = Φ z̃_k + e^{F (h − f)} Γ(f) u_{k−m−1} + Γ(h − f) u_{k−m}, a linear
        recurrence in [z̃_k; u_{k−1} … u_{k−m−1}]; it is stable iff this is < 1.
        Free rest directions (eigenvalue 1, unseen by the cost) are left out.
        """
        if not (math.isfinite(delay) and delay >= 0):
            raise ValueError(f'delay must be finite and >= 0 s, got {delay}')
        F, G = self._reduced(self.F), self._reduced(self.G, 'left')
        K = self.K if self.T_z is None else self.K @ self.T_z
        h = self.period
        m = int(delay // h)
        f = delay - m * h
        Phi, _ = _zoh(F, G, h)
        Phi_late, Gamma_late = _zoh(F, G, h - f)      # u_{k−m} over [t_k + f, t_{k+1})
        _, Gamma_early = _zoh(F, G, f)                # u_{k−m−1} over [t_k, t_k + f)
        n, du = G.shape
        lags = m + 1
        A = np.zeros((n + lags * du, n + lags * du))

        def held(j):                                   # the slot of u_{k−j}, j = 1 … m + 1
            return slice(n + (j - 1) * du, n + j * du)
        A[:n, :n] = Phi
        if m == 0:
            A[:n, :n] -= Gamma_late @ K
        else:
            A[:n, held(m)] += Gamma_late
        A[:n, held(m + 1)] += Phi_late @ Gamma_early
        A[held(1), :n] = -K
        for j in range(1, lags):
            A[held(j + 1), held(j)] = np.eye(du)
        return float(np.abs(np.linalg.eigvals(A)).max())

    def delay_margin(self, limit: float | None = None) -> float:
        """The smallest unmodeled command delay (s) that makes the closed loop unstable.

        The delay by which a command may act later than the policy assumes (its own
        tick, or the tick + a compensated ``command_delay``) before the sampled loop
        diverges (:meth:`delayed_spectral_radius` reaches 1): a timing budget for
        transport, scheduling jitter and a world's own step. Searched up to ``limit``
        (default 20 periods) on a grid of h/20, then refined to h/10⁴ (Brent); inf if
        the loop is stable all the way.
        """
        if limit is None and self._delay_margin is not None:
            return self._delay_margin
        h = self.period
        margin = self._search_delay_margin(20 * h if limit is None else float(limit))
        if limit is None:
            self._delay_margin = margin
        return margin

    def _search_delay_margin(self, limit: float) -> float:
        h = self.period
        excess = (lambda delay: self.delayed_spectral_radius(delay) - 1.0)
        lower = 0.0
        for upper in np.arange(1, int(math.ceil(limit / (h / 20))) + 1) * (h / 20):
            if excess(upper) >= 0:
                return float(brentq(excess, lower, upper, xtol=h * 1e-4))
            lower = upper
        return math.inf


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
    return _zoh(model.A, model.B, period)


def _zoh(A: np.ndarray, B: np.ndarray, period: float):
    """Exact ZOH step of ẋ = A x + B u over ``period`` s: Φ (d, d), Γ (d, du)."""
    d, du = B.shape
    M = np.zeros((d + du, d + du))
    M[:d, :d] = A
    M[:d, d:] = B
    E = expm(M * period)
    return E[:d, :d], E[:d, d:]
