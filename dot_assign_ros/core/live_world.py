# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The simulator's side of a live run (``timing`` is ``live``), without ROS.

It is what ``sim_node`` drives; the tasking nodes' side is :mod:`core.live`.

In live mode the world does not wait for its controllers. :class:`LiveWorld` drives a
:class:`~.run_loop.RunLoop` whose :class:`World` is stepped exactly at a fine step
h_f = h / ``substeps`` (h the scenario's control period), and owns the :class:`LossRule`.
Its caller tells it the run time τ (s since the world started) of every plan and command
as it arrives and asks for the states at the sample times it publishes; the run
integrates lazily:

* before the first plan the world holds still at τ = 0 (robots waiting to be tasked),
  so the predicted optimum at t = 0 is the one a live run is measured against;
* a command arriving at τ is held by its agent (zero-order hold) from the first fine
  step at or after τ + ``command_latency`` (``command_timing`` ``stamp``: its stamp +
  ``command_latency``, or the world's time if it has stepped past that); with
  probability ``command_drop`` it is lost on the way; a plan arriving at τ is in force
  from the first fine step after τ;
* :meth:`advance_to` steps the world to τ, adding each assigned agent's exact interval
  cost with the command it held (:func:`core.world.interval_costs`: one implementation);
* :meth:`states_at` gives the exact states at any τ between two fine steps (ZOH for
  the agents, the regulator's closed loop for the targets);
* :meth:`overdue` applies the loss rule to agents that stopped commanding;
* the run ends at the scenario's horizon.
"""

from __future__ import annotations

import heapq
import itertools
import math

import numpy as np

from .kinds import CommandTiming, EntityStatus, Timing
from .lockstep import Refused
from .lqt import zoh_discretize
from .planning import check_plan
from .run import LossRule, RunSummary, time_tolerance
from .run_loop import RunLoop

__all__ = ['LiveWorld', 'sample_times', 'ideal_live_run', 'STAMP_TOLERANCE']

#: s: a command due this little after a fine step is held from that step.
STAMP_TOLERANCE = 1e-6


def sample_times(period: float, jitter: float, count: int, rng) -> np.ndarray:
    """``count`` sample times (s) k·period + J_k, J_k uniform in [−jitter, jitter] (J_0 ≥ 0).

    Strictly increasing since jitter < period / 2 (ValueError otherwise).
    """
    if not (math.isfinite(period) and period > 0):
        raise ValueError(f'state period must be finite and > 0 s, got {period}')
    if not (math.isfinite(jitter) and 0 <= jitter < period / 2):
        raise ValueError(f'state_jitter must be in [0, state period / 2 = {period / 2:g}) s, '
                         f'got {jitter}')
    times = period * np.arange(count) + rng.uniform(-jitter, jitter, count)
    if count:
        times[0] = abs(times[0])
    return times


class LiveWorld:
    """One scenario free-running in run time τ (see module docstring).

    Parameters
    ----------
    scenario : Scenario
    loss_rule : LossRule
        Applied in run seconds: an agent silent for ``command_timeout`` (or, before its
        first command, ``startup_timeout`` after the world started) is lost.
    substeps : int
        Fine steps per control period (≥ 1).
    command_latency : float
        Injected delay (s, ≥ 0) between a command's arrival (``command_timing``
        ``stamp``: its stamp) and its effect.
    command_timing : CommandTiming
        When a command is held from (:class:`~dot_assign_ros.core.kinds.CommandTiming`).
    command_drop, state_drop : float
        Probability in [0, 1] that a command (a published state) is lost.
    state_period, state_jitter : float
        The state samples (s): :func:`sample_times` (period default: the control period).
    seed : int
        Seed of the drop and jitter draws.
    """

    def __init__(self, scenario, loss_rule: LossRule, substeps: int = 4,
                 command_latency: float = 0.0, command_drop: float = 0.0,
                 state_drop: float = 0.0, seed: int = 0, state_period: float | None = None,
                 state_jitter: float = 0.0,
                 command_timing: CommandTiming = CommandTiming.ARRIVAL):
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f'substeps must be an int >= 1, got {substeps!r}')
        if not (math.isfinite(command_latency) and command_latency >= 0):
            raise ValueError(f'command_latency must be finite and >= 0 s, got {command_latency}')
        for name, p in (('command_drop', command_drop), ('state_drop', state_drop)):
            if not 0.0 <= p <= 1.0:
                raise ValueError(f'{name} must be a probability in [0, 1], got {p}')
        self.scenario = sc = scenario
        self.step = sc.control_period / substeps
        self.substeps = substeps
        self.loop = loop = RunLoop(sc, period=self.step, prepare=True)
        self.control_pricing, self.world, self.ledger = loop.pricing, loop.world, loop.ledger
        self.pricing = self.world.pricing
        self.lost, self.removed = loop.lost, loop.removed
        self.loss_rule = loss_rule
        self.command_latency = float(command_latency)
        self.command_timing = CommandTiming(command_timing)
        self.late_commands = 0                # stamp timing: arrived after stamp + latency
        self.command_drop = float(command_drop)
        self.state_drop = float(state_drop)
        self.rng = np.random.default_rng(seed)
        self.state_period = float(state_period or sc.control_period)
        self.samples = sample_times(self.state_period, state_jitter,
                                    int(sc.duration / self.state_period) + 2, self.rng)
        self.sample_index = 0
        self.skipped_samples = 0
        self.held = np.zeros((sc.num_agents, self.world.input_dim))
        self._inputs: list = []                # heap of (due τ, seq, kind, payload)
        self._sequence = itertools.count()
        self.newest_stamp: dict = {}          # agent → newest command stamp taken (τ)
        self.last_command: dict = {}          # agent → observed τ its newest command arrived
        self.command_ages: list = []          # τ applied − τ stamped, per applied command
        self.lags: list = []                  # run s a sample went out after its time
        self.dropped = {'command': 0, 'state': 0}
        self.running = False
        self.finished = False
        self._partial = {}                    # δ → per-model exact maps over δ

    @property
    def optimum(self) -> float:
        """The predicted optimum at t = 0, computed once by the run loop."""
        return self.loop.optimum

    # ---------------------------------------------------------------- inputs
    def check_plan(self, plan) -> None:
        """PlanError unless ``plan`` is an assignment this world can adopt.

        The structural rules of :func:`core.planning.check_plan`; in live mode a plan's
        time is its maker's clock, not on the control grid.
        """
        sc = self.scenario
        check_plan(_at(plan, 0.0), sc.num_agents, sc.num_targets, sc.control_period,
                   active_agents=self.world.active_agents())

    def take_plan(self, plan, at: float, payload=None) -> bool:
        """Keep a checked plan that arrived at run time ``at`` (s).

        It is in force from the next fine step. The first plan starts the world (``at`` is
        then 0). Returns whether this plan started the world.
        """
        started = not self.running
        if started:
            self.running, at = True, 0.0
            # Stamps so far were relative to their arrival, not to the world's start.
            self.newest_stamp.clear()
        self._push(at, 'plan', (_at(plan, at), payload))
        return started

    def take_command(self, agent: int, u, stamp: float, at: float) -> None:
        """Queue agent's command u (du,) stamped ``stamp`` (run s) that arrived at ``at``.

        Refused if the agent is not active or the stamp is older than its newest; lost with
        probability ``command_drop``, else held from ``at + command_latency`` (``stamp``
        timing: from ``stamp + command_latency``, or from the world's time if it has
        stepped past that: late).
        """
        status = self.world.agent_status[agent]
        if status != EntityStatus.ACTIVE:
            raise Refused('inactive_agent', f'command from agent_{agent} ({status})')
        newest = self.newest_stamp.get(agent, -math.inf)
        if stamp < newest:
            raise Refused('stale_or_future_stamp', f'agent_{agent} command stamped '
                                                   f'{stamp:.6f} s, older than {newest:.6f} s')
        self.newest_stamp[agent] = stamp
        self.last_command[agent] = self.loss_rule.observe(at)
        if self.command_drop and self.rng.random() < self.command_drop:
            self.dropped['command'] += 1
            return
        due = at + self.command_latency
        if self.command_timing == CommandTiming.STAMP:
            # Late only if the world has stepped past its time (a world run behind its
            # clock takes commands that came after it on time).
            due = stamp + self.command_latency
            if due < self.world.time - time_tolerance(due):
                self.late_commands += 1
                due = self.world.time
        self._push(due, 'command', (agent, np.asarray(u, dtype=float), stamp))

    def _push(self, due, kind, payload):
        heapq.heappush(self._inputs, (float(due), next(self._sequence), kind, payload))

    # ---------------------------------------------------------------- stepping
    def advance_to(self, t: float):
        """Step the world to the last fine step at or before run time ``t``.

        Returns (events, adopted): the RunEvents of the steps, and the newest (plan,
        payload) that came into force (None if none did).
        """
        world, events, adopted = self.world, [], None
        if not self.running:
            return events, adopted
        while not self.finished and world.time + self.step <= t + time_tolerance(t):
            events += self.loop.begin_step()
            adopted = self._apply_inputs() or adopted
            events += self.loop.step(self.held)
            self.finished = world.done
        if not self.finished:
            # What is due at the step reached is held from it: states_at(t) carries the
            # world from there under it.
            adopted = self._apply_inputs() or adopted
        return events, adopted

    def _apply_inputs(self):
        """Apply the plans and commands due by the current fine step."""
        world, adopted = self.world, None
        now = world.time
        # A timed command due on this step may come out a fraction of a µs after it: its
        # stamp and the run's origin are floats of the clock's epoch (ulp 0.24 µs).
        while self._inputs and self._inputs[0][0] <= now + max(time_tolerance(now),
                                                               STAMP_TOLERANCE):
            _, _, kind, payload = heapq.heappop(self._inputs)
            if kind == 'plan':
                self.ledger.receive(*payload)
            else:
                agent, u, stamp = payload
                if world.agent_status[agent] == EntityStatus.ACTIVE:
                    self.held[agent] = 0.0                 # a mixed swarm's rows are padded
                    self.held[agent, :len(u)] = u
                    self.command_ages.append(now - stamp)
        found = self.loop.adopt_in_force()
        if found is not None and found[2]:
            adopted = found[:2]
        return adopted

    def due_sample(self, t: float) -> float | None:
        """The newest sample time (s) at or before run time ``t`` not yet taken, or None.

        Older ones not taken are missed (counted in ``skipped_samples``).
        """
        due = int(np.searchsorted(self.samples, t, side='right')) - 1
        if due < self.sample_index:
            return None
        self.skipped_samples += due - self.sample_index
        self.sample_index = due + 1
        return float(self.samples[due])

    def states_at(self, t: float):
        """Exact states at run time ``t`` in [world.time, world.time + step].

        Agents (n, d) under the commands they hold, targets (m, d) under their regulators.
        """
        world = self.world
        delta = max(0.0, t - world.time) if self.running else 0.0
        if delta <= time_tolerance(t):
            return world.x.copy(), world.y.copy()
        maps = self._partial.get(delta)
        if maps is None:
            models = self.scenario.models
            maps = ({name: zoh_discretize(models[name], delta)
                     for name in set(world.agent_models)},
                    {name: self.pricing.regulator(name).transition(delta)
                     for name in set(world.target_models)})
            self._partial = {delta: maps}          # samples rarely share a δ; keep one
        x, y = world.x.copy(), world.y.copy()
        for name, (Phi, Gamma) in maps[0].items():
            rows = [i for i, m in enumerate(world.agent_models) if m == name]
            d, du = Gamma.shape
            x[rows, :d] = world.x[rows, :d] @ Phi.T + self.held[rows, :du] @ Gamma.T
        for name, E in maps[1].items():
            cols = [j for j, m in enumerate(world.target_models) if m == name]
            d = len(E)
            y[cols, :d] = world.goals[cols, :d] + (world.y[cols, :d] - world.goals[cols, :d]) @ E.T
        return x, y

    def published(self, entities) -> list:
        """The entities (indices) whose state sample is not dropped (``state_drop``)."""
        if not self.state_drop:
            return list(entities)
        kept = [e for e in entities if self.rng.random() >= self.state_drop]
        self.dropped['state'] += len(entities) - len(kept)
        return kept

    def overdue(self, t: float) -> list:
        """Apply the loss rule at run time ``t``: the agents it marks lost, as RunEvents."""
        if self.finished:
            return []
        world, rule = self.world, self.loss_rule
        t = rule.observe(t)
        if not self.running:
            return []
        missing = [i for i in world.active_agents()
                   if t - self.last_command.get(i, 0.0)
                   >= rule.limit(1 if i in self.last_command else 0)]
        for i in missing:
            self.held[i] = 0.0
        return self.loop.mark_lost(missing)

    # ---------------------------------------------------------------- the end
    def summary(self, wall_time: float, dropped_messages: int = 0) -> RunSummary:
        """The run's summary; ``wall_time`` (s) from the world's start to now."""
        world = self.world
        steps = int(round(world.time / self.scenario.control_period))
        # The cost-to-go is the controllers' own (control-period) designs'.
        return self.loop.summary(
            steps=steps, wall_time=float(wall_time),
            real_time_factor=float(world.time / wall_time) if wall_time > 0 else math.inf,
            stepping_wall_time=float(wall_time),
            steps_per_second=float(steps / wall_time) if wall_time > 0 else math.inf,
            dropped_messages=int(dropped_messages),
            timing=str(Timing.LIVE),
            sim_lag_median=_quantile(self.lags, 0.5), sim_lag_max=_quantile(self.lags, 1.0),
            command_age_median=_quantile(self.command_ages, 0.5),
            command_age_max=_quantile(self.command_ages, 1.0),
            late_commands=self.late_commands)


def _at(plan, t: float):
    """``plan`` moved to run time ``t``, keeping how long it holds."""
    from dataclasses import replace
    return replace(plan, time=float(t), valid_until=t + (plan.valid_until - plan.time))


def _quantile(values, q: float) -> float:
    return float(np.quantile(values, q)) if len(values) else math.nan


def ideal_live_run(scenario, latency: float = 0.0, substeps: int = 4,
                   command_delay: float = 0.0, state_period: float | None = None,
                   state_delay: float = 0.0) -> RunSummary:
    """A live run with the controllers' own logic in the loop, without ROS.

    At every control tick t_k = k h each assigned agent's :class:`core.live.LiveController`
    (compensating ``command_delay`` s) takes the newest exact state sample (one every
    ``state_period`` s, default h) stamped at or before t_k − ``state_delay``, and its
    command arrives at the world ``latency`` s after t_k (the optimal plan at t = 0).
    With no latency, delays or compensation it flies the lockstep run exactly (total =
    the predicted optimum, to round-off); with them it is the cost that the delays alone
    cost, a floor for the live graph, and a deterministic reproduction of it.
    """
    from .live import Exponentials, LiveController
    run = LiveWorld(scenario, LossRule(1e9, 1e9), substeps=substeps, state_period=state_period)
    plan = run.loop.start_plan            # the optimum, computed once, flown
    run.take_plan(plan, 0.0)
    h, world, models = scenario.control_period, run.world, scenario.models
    exponentials = Exponentials()      # the agents' intervals are common: computed once
    controllers = [LiveController(models[name], command_delay, keep=1.0 + state_delay,
                                  exponentials=exponentials)
                   for name in world.agent_models]
    samples: list = []                     # (stamp, agents (n, d), targets (m, d))
    for k in range(scenario.num_steps):
        t = k * h
        while run.sample_index < len(run.samples) and \
                run.samples[run.sample_index] <= t + time_tolerance(t):
            stamp = run.due_sample(run.samples[run.sample_index])
            run.advance_to(stamp)
            samples.append((stamp, *run.states_at(stamp)))
        run.advance_to(t)
        usable = [s for s in samples if s[0] <= t - state_delay + time_tolerance(t)]
        if not usable:
            continue
        del samples[:len(usable) - 1]      # older samples are never used again
        stamp, x, y = usable[-1]
        for i in world.active_agents():
            j = world.assigned[i] if world.assigned[i] >= 0 else plan.assignment.get(i, -1)
            if j < 0:
                continue
            lqt = run.control_pricing.pair(world.agent_models[i], world.target_models[j])
            regulator = run.control_pricing.regulator(world.target_models[j])
            da, dt = lqt.agent_model.state_dim, lqt.target_model.state_dim
            u = controllers[i].command(t, lqt, regulator, (stamp, x[i, :da]),
                                       (stamp, y[j, :dt]), world.goals[j, :dt])
            controllers[i].sent(t, u)
            run.take_command(i, u, stamp=t, at=t + latency)
    run.advance_to(scenario.duration)
    return run.summary(math.nan)
