# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""sim_node's live timing: the ROS side of :class:`core.live_world.LiveWorld`.

The world runs on the node's clock (the wall clock times ``real_time_factor``, or
``/clock`` under ``use_sim_time``; :class:`core.sim_timing.SimClock`) at a fine step,
holds each agent's newest command, and publishes states at ``state_rate`` stamped on
that clock; it holds still at t = 0 until the first plan. Optional ``state_jitter``,
``command_latency``, ``command_drop`` and ``state_drop`` make it a harder world.
"""

from __future__ import annotations

from .. import msg_conversions as conv
from ..core.kinds import CommandTiming, Timing
from ..core.live_world import LiveWorld
from ..core.lockstep import Refused
from ..core.sim_timing import SimClock

__all__ = ['LiveTiming']


class LiveTiming:
    """The live mode of ``node`` (a :class:`sim_node.SimNode`), from its live parameters."""

    timing = Timing.LIVE

    def __init__(self, node, loss_rule):
        self.node = node
        parameters = node.parameters         # declared and checked from its schema
        state_rate = parameters['state_rate']
        self.run = LiveWorld(
            node.scenario, loss_rule, substeps=parameters['substeps'],
            command_latency=parameters['command_latency'],
            command_timing=CommandTiming(parameters['command_timing']),
            command_drop=parameters['command_drop'],
            state_period=1.0 / state_rate if state_rate > 0 else None,
            state_jitter=parameters['state_jitter'], state_drop=parameters['state_drop'],
            seed=parameters['drop_seed'])
        self.world_lag = parameters['world_lag']
        self.clock = SimClock(lambda: node.get_clock().now().nanoseconds * 1e-9,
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
    def command_step(self, stamp) -> float:
        """A command's stamp (``sec``, ``nanosec``) in s on the node's clock."""
        return conv.stamp_to_seconds(stamp)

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
        self.node.out.separation()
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
