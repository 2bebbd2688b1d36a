# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""ROS-free reference simulator: a scenario run to its end under one policy.

``dyn`` plans once with the exact LQT cost and re-plans only at events;
``emd`` re-solves the distance-based assignment every ``replan_period``. In
``digital`` mode controllers act at the control period with zero-order hold
and the world steps exactly (what the node graph does); in ``continuous``
mode the continuous LQT policy is integrated with RK45 (the paper's setting).

With a scenario ``safety_radius`` > 0 (digital mode) every active agent's LQT command goes
through the safety filter (:func:`dot_assign_ros.core.safety.filter_commands`) before the
world holds it: the world integrates, and accounts the exact cost of, the filtered input.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import time

import numpy as np

from .kinds import Mode, Policy, values
from .planning import make_plan, PlanOptions, Pricing
from .run import ReplanSchedule, RunSummary
from .run_loop import RunLoop
from .safety import BarrierModel, DEFAULT_GAINS, filter_commands, SafetySettings
from .separation import Separation

__all__ = ['SimulationResult', 'simulate']


@dataclass
class SimulationResult:
    """Everything a run produced.

    Attributes
    ----------
    times : array (K + 1,)
        Sample times (s).
    cumulative_cost : array (K + 1, n)
        Each agent's cost accrued up to each time.
    agent_trajectories : array (K + 1, n, d)
    target_trajectories : array (K + 1, m, d)
        States; NaN while an entity is inactive (rows zero-padded as the scenario's
        in a mixed swarm).
    total_cost : float
    predicted_optimum : float
        Σ C[i, σ(i)] of the optimal (dyn) plan at t = 0.
    remaining_cost : float
        Cost-to-go of the still-assigned agents at the end; for a dyn run with
        no captures or events, total_cost + remaining_cost = predicted_optimum.
    switches : int
    plans : list of Plan
    captures : list of Capture
    assignment_time : float
        Wall time (s) of all planning (cost matrices and solves).
    separation : Separation
        Closest approach and safety-radius violations over the run.
    safety_filter : bool
        Whether the safety filter acted; ``filtered_commands`` and ``infeasible_commands``
        count the agent-steps it changed by its QP and those whose QP was infeasible
        (flown with the least-violation command).
    run_summary : RunSummary
        What :meth:`summary` returns.
    """

    scenario_name: str
    policy: str
    mode: str
    times: np.ndarray
    cumulative_cost: np.ndarray
    agent_trajectories: np.ndarray
    target_trajectories: np.ndarray
    total_cost: float
    predicted_optimum: float
    remaining_cost: float
    switches: int
    plans: list
    captures: list
    removed_agents: list
    assignment_time: float
    wall_time: float
    final_assignment: dict = field(default_factory=dict)
    separation: Separation = None
    safety_filter: bool = False
    filtered_commands: int = 0
    infeasible_commands: int = 0

    run_summary: RunSummary = None

    def summary(self) -> RunSummary:
        """The run's :class:`RunSummary` (the schema the graph and the analysis report).

        The run loop's (:meth:`core.run_loop.RunLoop.summary`), made as the run ended.
        """
        return self.run_summary


def simulate(scenario, policy: str = 'dyn', mode: str = 'digital', backend: str = 'auto',
             pricing: Pricing | None = None, safety_filter: bool = True,
             barrier_gains: tuple = DEFAULT_GAINS,
             sensing_radius: float | None = None) -> SimulationResult:
    """Run ``scenario`` to its end under ``policy`` in ``mode``.

    Parameters
    ----------
    scenario : Scenario
    policy : {'dyn', 'emd'}
    mode : {'digital', 'continuous'}
    backend : {'pot', 'scipy', 'sparse', 'auto'}
        Assignment solver (auto: the certified sparse solver for large swarms).
    pricing : Pricing, optional
        Reuse designs across runs of the same models and mode.
    safety_filter : bool
        Filter the commands when the scenario has a ``safety_radius`` > 0 (False: fly
        the nominal commands and only measure separation).
    barrier_gains : (float, float)
        α₁, α₂ (1/s) of the barrier (:class:`~.safety.SafetySettings`).
    sensing_radius : float, optional
        m; default :class:`~.safety.SafetySettings`'.
    """
    if policy not in values(Policy):
        raise ValueError(f'policy must be one of {values(Policy)}, got {policy!r}')
    if mode not in values(Mode):
        raise ValueError(f'mode must be one of {values(Mode)}, got {mode!r}')
    safety = None
    if safety_filter and scenario.safety_radius > 0:
        if mode != Mode.DIGITAL:
            raise ValueError('the safety filter changes held commands: it needs mode '
                             f"'digital', got {mode!r} (or safety_radius 0)")
        safety = SafetySettings(scenario.safety_radius, *barrier_gains,
                                sensing_radius=sensing_radius)
        barriers = {name: BarrierModel.of(scenario.models[name])
                    for name in set(scenario.agent_models)}
        barrier_of = [barriers[name] for name in scenario.agent_models]
    filtered = infeasible = 0
    wall_start = time.perf_counter()
    loop = RunLoop(scenario, mode, pricing=pricing, backend=backend)
    world, pricing = loop.world, loop.pricing
    schedule = ReplanSchedule(policy, scenario.step_of(scenario.replan_period))
    K = scenario.num_steps
    n = scenario.num_agents
    times = np.arange(K + 1) * scenario.control_period
    cumulative = np.zeros((K + 1, n))
    agent_traj = np.full((K + 1,) + scenario.agent_states.shape, np.nan)
    target_traj = np.full((K + 1,) + scenario.target_states.shape, np.nan)

    plans = []
    for k in range(K + 1):
        loop.begin_step()
        agents, targets = world.active_agents(), world.active_targets()
        agent_traj[k, agents] = world.x[agents]
        target_traj[k, targets] = world.y[targets]
        cumulative[k] = world.cumulative_cost
        if k == K:
            break
        if schedule.reason(k, world.time, loop.ledger.current, world.agent_status,
                           world.target_status):
            if k == 0 and policy == Policy.DYN:
                plan = loop.start_plan
            else:
                plan = make_plan(pricing, policy, world.time, **world.plan_inputs(),
                                 options=PlanOptions(backend, scenario.emd_exponent,
                                                     plan_id=len(plans)))
            plan.valid_until = schedule.valid_until(plan.time, scenario.control_period,
                                                    world.next_event_time())
            loop.adopt(plan)
            plans.append(plan)
        u = None
        if mode == Mode.DIGITAL:
            u = world.policy_inputs()
            if safety is not None:
                result = filter_commands(barrier_of, world.x, u, world.active_agents(), safety)
                u = result.commands
                filtered += result.filtered
                infeasible += result.infeasible
        loop.step(u)
    wall_time = time.perf_counter() - wall_start
    summary = loop.summary(policy=str(policy), steps=K, wall_time=wall_time,
                           filtered_commands=filtered, infeasible_commands=infeasible)
    return SimulationResult(
        scenario_name=scenario.name, policy=str(policy), mode=str(mode), times=times,
        cumulative_cost=cumulative, agent_trajectories=agent_traj,
        target_trajectories=target_traj, total_cost=summary.total_cost,
        predicted_optimum=summary.predicted_optimum, remaining_cost=summary.remaining_cost,
        switches=summary.switches, plans=plans, captures=list(world.captures),
        removed_agents=summary.removed_agents, assignment_time=summary.assignment_time,
        wall_time=wall_time, final_assignment=summary.final_assignment,
        separation=world.separation.result(), safety_filter=safety is not None,
        filtered_commands=filtered, infeasible_commands=infeasible, run_summary=summary)
