# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""sim_node's live timing: the ROS side of :class:`core.live_world.LiveRun`.

The world runs on the node's clock (the wall clock times ``real_time_factor``, or
``/clock`` under ``use_sim_time``; :class:`core.sim_timing.RunClock`) at a fine step,
holds each agent's newest command, and publishes states at ``state_rate`` stamped on
that clock; it holds still at t = 0 until the first plan. Optional ``state_jitter``,
``command_latency``, ``command_drop`` and ``state_drop`` make it a harder world.
"""

from __future__ import annotations

import math

from .. import msg_conversions as conv
from ..core.kinds import CommandTiming
from ..core.live_world import LiveRun
from ..core.lockstep import Refused
from ..core.sim_timing import RunClock
from ..ros.parameters import enum_parameter

__all__ = ['LiveTiming']


class LiveTiming:
    """The live mode of ``node`` (a :class:`sim_node.SimNode`): declares its parameters."""

    def __init__(self, node, loss_rule):
        self.node = node
        state_rate = node.parameter('state_rate', 0.0, 'live: states published per s '
                                    '(Hz, > 0; 0: the control rate)')
        if state_rate < 0 or not math.isfinite(state_rate):
            raise ValueError(f'parameter state_rate must be finite and >= 0 Hz, '
                             f'got {state_rate}')
        self.run = LiveRun(
            node.scenario, loss_rule,
            substeps=node.parameter('substeps', 4, 'live: fine steps per control period '
                                    'the world is integrated at (commands act at them)'),
            command_latency=node.parameter('command_latency', 0.0, 'live: injected delay '
                                           '(s) from a command arriving (command_timing '
                                           'stamp: from its stamp) to its effect'),
            command_timing=enum_parameter('command_timing', node.parameter(
                'command_timing', str(CommandTiming.ARRIVAL), 'live: a command is held '
                'from its arrival (arrival) or from its stamp (stamp, a timed command; '
                'from when it comes if the world has stepped past that) + '
                'command_latency'), CommandTiming),
            command_drop=node.parameter('command_drop', 0.0, 'live: probability that a '
                                        'command is lost'),
            state_period=1.0 / state_rate if state_rate > 0 else None,
            state_jitter=node.parameter('state_jitter', 0.0, 'live: each state sample '
                                        'time is off its grid by up to this (s, < half '
                                        'the state period)'),
            state_drop=node.parameter('state_drop', 0.0, 'live: probability that a '
                                      'published state sample is lost'),
            seed=node.parameter('drop_seed', 0, 'live: seed of the jitter and drops'))
        self.world_lag = node.parameter(
            'world_lag', 0.0, 'live: s the world is stepped behind its clock (its states '
            'go out that much later): a timed command this sim takes up to that late '
            '(its executor busy) still acts at its stamp + command_latency')
        if not (math.isfinite(self.world_lag) and self.world_lag >= 0):
            raise ValueError(f'parameter world_lag must be finite and >= 0 s, '
                             f'got {self.world_lag}')
        self.clock = RunClock(lambda: node.get_clock().now().nanoseconds * 1e-9,
                              node.get_parameter('use_sim_time').value,
                              node.real_time_factor)
        loss_rule.scale_check_gap(self.clock.rate)      # looks on the node's clock, gaps in τ
        self.description = (f'live, states at {1 / self.run.state_period:g} Hz, commands '
                            f'held from their {self.run.command_timing}')

    def create_timers(self):
        self.node.create_timer(self.clock.tick_period(self.run.state_period,
                                                      self.node.scenario.control_period),
                               self._tick)

    def start(self):
        self.node.out.status()

    # ----------------------------------------------------------------- inputs
    def command_step(self, msg) -> float:
        """A command's stamp (s on the node's clock)."""
        return conv.stamp_to_seconds(msg.header.stamp)

    def admit_command(self, agent: int, stamp: float) -> float:
        """The run time (s) the command arrived at."""
        return self.clock.now()

    def wants_command(self, agent: int, stamp: float) -> bool:
        return not self.run.finished

    def take_command(self, agent: int, stamp: float, u, arrived: float):
        try:
            self.run.take_command(agent, u, self.clock.since_start(stamp), arrived)
        except Refused as refused:
            self.node.drops.drop(refused.reason, str(refused))

    def take_plan(self, plan, msg):
        if self.run.take_plan(plan, self.clock.now(), msg):     # the world starts now
            self.clock.start(grid=self.run.step)
            # The state at the start goes out at once: until a state stamped from the start
            # on comes, the tasking nodes carry the held-still one forward as if it moved.
            sample = self.run.due_sample(0.0)
            if sample is not None:
                self._publish_states(sample, self.clock.stamp(sample))

    # ---------------------------------------------------------------- stepping
    def _tick(self):
        node, run, clock = self.node, self.run, self.clock
        if not node.started or run.finished:
            return
        world = run.world
        if not run.running:
            # Held still at t = 0 until the first plan: the initial states, stamped now.
            stamp = clock.frozen_sample(run.state_period)
            if stamp is not None:
                self._publish_states(0.0, stamp)
            return
        tau = max(0.0, clock.now() - self.world_lag)
        sample = run.due_sample(tau)
        if sample is not None:
            self._advance(sample)
            self._publish_states(sample, clock.stamp(sample))
            run.lags.append(clock.lag(sample))
        self._advance(tau)
        if not clock.sim_time:
            node.out.clock(clock.stamp(world.time))
        if run.finished:
            node.finish(run.summary(clock.wall_elapsed(), node.drops.total))

    def _advance(self, tau):
        events, adopted = self.run.advance_to(tau)
        self.node.out.events(events)
        if events:
            self.node.out.status()
        self.node.out.adopted(adopted)

    def _publish_states(self, tau, stamp):
        run = self.run
        x, y = run.states_at(tau)
        self.node.out.states(x, y, stamp, run.published(run.world.active_agents()),
                             run.published(run.world.active_targets()))

    def overdue(self) -> list:
        return self.run.overdue(self.clock.now())

    def after_loss(self):
        self.node.out.status()

    # ------------------------------------------------------------------ the end
    def clock_stamp(self, t: float) -> float:
        return self.clock.stamp(t)

    def diagnostic_counts(self) -> dict:
        return {'injected_command_drops': self.run.dropped['command'],
                'injected_state_drops': self.run.dropped['state'],
                'skipped_state_samples': self.run.skipped_samples,
                'late_commands': self.run.late_commands}
