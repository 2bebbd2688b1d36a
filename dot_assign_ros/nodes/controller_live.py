# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""controller_node's live timing: a controller that tasks any world, on a timer.

The agent is the fleet member named by the namespace's last token (``<graph>/cf3``);
states come at any stamp from any usual publisher (:data:`qos.STATE_LIVE`), and a timer at
the control period (one for all the controllers of a process: :func:`tick_together`; its
ticks and the commands' stamps are on the timer's schedule, exactly a period apart) takes
the newest own and target states, carries both exactly to the time its command will act,
the tick + ``command_delay`` (:class:`core.live.LiveController`: the agent under the
commands it sent, the target under its regulator), and publishes the digital LQT command
on the fleet's command topic, as the member's ``command_type``
(:class:`ros.channels.CommandPublisher`: today's types, ``TwistStamped``, full-state
setpoints, a user's adapter) in the fleet's ``frame``; with ``min_command_rate`` a steady
timer sends the held command again whenever no tick sent one within 1/rate. What to
command is :func:`core.commanding.decide_command`'s, which never waits: no target, a
missing input or an own or target state older than ``state_timeout`` gives the model's
safe command (:meth:`LinearModel.safe_input`), the last two with a diagnostic, never a
stale action.
"""

from __future__ import annotations

import math
import time

import numpy as np
from rclpy.clock import Clock, ClockType

from .. import msg_conversions as conv
from ..command_adapters import AdapterError
from ..core.commanding import Act, AWAITING_STATE_AFTER_PLAN, decide_command, ORDINARY
from ..core.estimation import agent_filter, EstimatedStates, target_filter
from ..core.fleet import FleetError, POSE_STAMPED
from ..core.kinds import Timing
from ..core.live import (closed_loop_preview, CommandHistory, LiveController, NewestStates,
                         propagate_agent)
from ..core.safety import barrier_models, neighbours_of, safe_command
from ..ros import qos, topics
from ..ros.channels import (CommandPublisher, goal_channel, live_state_channel,
                            LiveStateIntake, offer_live_state)
from ..ros.parameters import command_delay_of, fleet_of_values
from ..ros.topics import resolve_topic

__all__ = ['LiveControl', 'LiveTargets', 'LiveSwarm', 'tick_together', 'log_delay_margins']


class LiveControl:
    """The live timing of ``node`` (a :class:`controller_node.ControllerNode`).

    Parameters
    ----------
    node : ControllerNode
        Its roster (a Fleet), agent, model and plan are set; this adds the command
        publisher, the state subscriptions and the policy.
    targets : LiveTargets, optional
        The targets' states as another controller of this process hears them (one
        subscription per target a process).
    exponentials : core.live.Exponentials, optional
        The propagation's exponentials, shared by the controllers of a process (they
        tick together: :func:`tick_together`).
    """

    #: The ``timing`` it is (:data:`controller_node.TIMINGS`).
    timing = Timing.LIVE
    #: A missing input gives the safe command (:func:`core.commanding.decide_command`).
    waits = False

    @staticmethod
    def roster_of(parameters: dict):
        """The Fleet to task (its file, else the one the scenario implies)."""
        return fleet_of_values(parameters)

    @staticmethod
    def agent_of(node, fleet) -> tuple:
        """(index, name) of the fleet member the namespace's last token names."""
        name = node.get_namespace().rstrip('/').rpartition('/')[2]
        try:
            return fleet.agent_index(name), name
        except FleetError as err:
            raise ValueError(f'controller namespace {node.get_namespace()!r}: {err} (run it '
                             'in [<graph namespace>]/<agent name>)') from None

    @classmethod
    def serve(cls, nodes) -> None:
        """A process's live controllers: one timer ticks them all; their delay margins."""
        tick_together(nodes)
        log_delay_margins(nodes)

    def __init__(self, node, targets=None, exponentials=None):
        self.node = node
        fleet = node.roster
        self.member = member = fleet.agents[node.agent]
        self.state_timeout = node.parameters['state_timeout']
        self.command_delay = command_delay_of(node.parameters, node.period)
        self.state_intake = LiveStateIntake(node, node.drops)
        self.newest = NewestStates()          # 'own' → (stamp, state)
        self.policy = LiveController(node.model, self.command_delay,
                                     keep=max(10.0, 4 * self.state_timeout),
                                     exponentials=exponentials)
        # Poses only: the state is its filter's, on the agent's model under the commands
        # this controller sent (the policy's history, held from when each acts).
        self.estimates = EstimatedStates(self.newest)
        if member.state_type == POSE_STAMPED:
            self.estimates.track('own', agent_filter(member, node.model, self.policy.history,
                                                     self.policy.exponentials))
        self.last_warning: dict = {}           # reason → time.monotonic() of its last log
        self.first_plan_at = None              # node clock s the first plan came
        self.flying = False                    # whether a policy command has gone out
        self.safe_commands: dict = {}          # reason → count
        # The member's command type (AdapterError, a ValueError, if it cannot carry the
        # model's inputs: a user adapter's check; the built-ins are refused at load).
        try:
            self.cmd_pub = CommandPublisher(
                node, node.model, resolve_topic(member.command_topic, node.graph_namespace),
                topics.CMD.profile, command_type=member.command_type, agent=node.name,
                frame=fleet.frame)
        except AdapterError as err:
            raise ValueError(f'agents[{node.name}].command_type: {err}') from None
        self.held = None                       # (publish arguments, wall s) of the newest
        self.commands_repeated = 0
        if member.min_command_rate > 0:
            # A steady timer: it runs when no tick does (no /clock yet, a control period
            # longer than 1/rate, a stalled tick) and repeats the held command then.
            node.create_timer(1.0 / member.min_command_rate, self._keep_rate,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.subscribe_state(self.newest, 'own', member, node.model, self.estimates)
        # Every target's state, heard before a plan needs it (a subscription made when the
        # plan comes would leave the agent on safe commands until discovery completes).
        self.targets = targets if targets is not None else LiveTargets(self)
        # No timer of its own: the process's controllers tick together (tick_together).

    def shared(self) -> dict:
        """What the next controller of this process shares: the targets' intake."""
        return {'targets': self.targets}

    def swarm_intake(self):
        """Every agent's newest state, for the safety filters of this process."""
        return LiveSwarm(self)

    # ----------------------------------------------------------------- inputs
    def subscribe_state(self, store, key, member, model, estimates=None):
        """``member``'s states (its poses through ``estimates``) into ``store`` at ``key``."""
        node = self.node
        channel = live_state_channel(model, member.state_type, node.roster.frame)
        return self.state_intake.subscribe(
            member, channel, resolve_topic(member.state_topic, node.graph_namespace),
            lambda m: self._on_state(store, key, member.name, channel, m, estimates),
            qos.STATE_LIVE)

    def _on_state(self, store, key, name, channel, msg, estimates=None):
        node = self.node
        offer_live_state(store, key, name, channel, msg, node.world_frame, node.now(),
                         self.state_timeout, node.drops, estimates)

    def adopted(self, plan):
        """A new plan: the timer commands; the first one's time is kept."""
        if self.first_plan_at is None:
            self.first_plan_at = self.node.now()

    # ---------------------------------------------------------------- command
    def tick(self, t: float):
        """Command for tick ``t`` (s on the node's clock)."""
        node = self.node
        u, flown = self._command(t)
        if node.safety is not None:
            filtered = self._filter(t, u)
            if not np.array_equal(filtered, u):
                flown = None                     # the look-ahead was of the policy's u
            u = filtered
        state = flown[2] if flown is not None else self._predicted(t)
        if state is None and self.cmd_pub.needs_state:
            node.drops.drop('no_state_for_command', f't = {t:.6f} s: no state of '
                                                    f'{node.name} heard yet')
            return
        preview = () if flown is None or not self.cmd_pub.preview_steps else \
            closed_loop_preview(*flown, self.cmd_pub.preview_steps, self.policy.exponentials)
        sent = (u, t, self.command_frame(), state, preview)
        try:
            self.cmd_pub.publish(*sent)
        except conv.ConversionError as err:
            node.drops.drop('unsendable_command', f't = {t:.6f} s: {err}')
            u = node.model.safe_input()
            sent = (u, t, self.command_frame(), state, ())
            self.cmd_pub.publish(*sent)
        self.policy.sent(t, u)
        if node.swarm is not None:
            node.swarm.sent(node.agent, t + self.command_delay, u)
        self.held = (sent, time.monotonic())
        node.commands_sent += 1
        node.last_step = int(t / node.period)

    def command_frame(self) -> str:
        return self.cmd_pub.frame_id(self.node.world_frame)

    def _command(self, t: float):
        """(u, flown) at ``t``: the policy on the states carried to t, else the safe one.

        ``flown``: (lqt, regulator, x, y, goal) the policy decided on, or None.
        """
        node, targets = self.node, self.targets
        own = self.newest.newest('own')
        decision = decide_command(node.model, node.plan, node.agent, t, own,
                                  targets.newest.newest, targets.goals.get, waits=self.waits,
                                  state_timeout=self.state_timeout,
                                  fresh_since=None if self.flying else self.first_plan_at)
        if decision.act is not Act.POLICY:
            self._report(decision)
            return decision.u, None
        self.flying = True
        target_model = node.roster.target_models[decision.target]
        lqt = node.pricing.pair(self.member.model, target_model)
        regulator = node.pricing.regulator(target_model)
        goal = np.asarray(decision.goal, dtype=float)
        x, y = self.policy.carried(t, regulator, own, decision.target_state, goal)
        return lqt.control(x[None], y[None], goal[None])[0], (lqt, regulator, x, y, goal)

    def _report(self, decision):
        """Count a safe command that is not the run's ordinary course; warn of a fault."""
        reason = decision.reason
        if reason in ORDINARY:
            return
        if reason == AWAITING_STATE_AFTER_PLAN:
            self.safe_commands[reason] = self.safe_commands.get(reason, 0) + 1
            return
        name = self.node.roster.targets[decision.target].name
        if decision.age is None:
            detail = f'{reason.replace("_", " ")} (target {name})'
        else:
            who = self.node.name if reason == 'stale_state' else name
            detail = (f'state of {who} is {decision.age:.3f} s old '
                      f'(state_timeout {self.state_timeout} s)')
        n = self.safe_commands[reason] = self.safe_commands.get(reason, 0) + 1
        # Throttled here: rclpy's throttle_duration_sec inspects the caller's frame on
        # every call, which cost a third of a loaded controllers process at 50 Hz.
        now = time.monotonic()
        if now - self.last_warning.get(reason, -math.inf) >= 1.0:
            self.last_warning[reason] = now
            self.node.get_logger().warning(f'safe command ({reason}, #{n}): {detail}')

    def _filter(self, t: float, u):
        """``u`` through the safety filter at the time it will act, t + command_delay.

        The agent is carried there under the commands it sent (as its policy is), the
        others from their newest fresh states under zero input: each enforces its own half
        of every pair (:mod:`core.safety`), so their commands are theirs to keep apart.
        Without a fresh own state there is nothing to filter from: ``u`` is the safe command.
        """
        node = self.node
        own = self.newest.newest('own')
        if own is None or t - own[0] > self.state_timeout:
            return u
        acts = t + self.command_delay
        x = propagate_agent(node.model, own[1], own[0], acts, self.policy.history,
                            self.policy.exponentials)
        carried = node.swarm.carried(acts, t - self.state_timeout, self.policy.exponentials)
        others = neighbours_of(node.swarm.barriers,
                               {i: y for i, y in carried.items() if i != node.agent}, node.agent)
        result = safe_command(node.barrier, x, u, others, node.safety)
        node.filter_counts.count(result)
        return result.command

    def _predicted(self, t: float):
        """The agent's state its model predicts when tick ``t``'s command acts, or None.

        From its newest state under the commands sent (None: no state heard, or the
        command type does not use it).
        """
        own = self.newest.newest('own')
        if own is None or not self.cmd_pub.needs_state:
            return None
        return self.policy.carried(t, None, own, None, None)[0]

    def _keep_rate(self):
        """``min_command_rate``: send the held command again if none went out within 1/rate.

        The newest command as it was sent (its stamp, predicted state and look-ahead, so a
        world extrapolating a setpoint from its stamp gets the same trajectory, and a
        catch-up tick is never older than a repeat); before the first tick, the safe
        command stamped on the tick grid at or before now (0 before a ``/clock``).
        """
        node = self.node
        wall = time.monotonic()
        if self.held is not None and wall - self.held[1] < 1.0 / self.member.min_command_rate:
            return
        if self.held is not None:
            sent = self.held[0]
        else:
            t = math.floor(max(0.0, node.now()) / node.period) * node.period
            state = self._predicted(t)
            if state is None and self.cmd_pub.needs_state:
                return
            sent = (node.model.safe_input(), t, self.command_frame(), state, ())
        try:
            self.cmd_pub.publish(*sent)
        except conv.ConversionError as err:
            node.drops.drop('unsendable_command', f'repeat at t = {sent[1]:.6f} s: {err}')
            return
        self.held = (sent, wall)
        self.commands_repeated += 1

    # ------------------------------------------------------------ diagnostics
    def diagnostic_counts(self) -> dict:
        counts = {f'safe_{k}': v for k, v in self.safe_commands.items()}
        counts['commands_repeated'] = self.commands_repeated
        return counts

    def diagnostics_stamp(self, step: int):
        """The node's clock now (the world's, which stamps the states)."""
        return self.node.get_clock().now().to_msg()

    def intake_entries(self) -> list:
        """A second publisher on a state topic gets a status of its own."""
        return self.state_intake.diagnostics_entries(self.node.get_fully_qualified_name())


class LiveTargets:
    """Every fleet target's newest state and goal (file or latched topic).

    Heard through one controller (a :class:`LiveControl`) for all the controllers of its
    process.

    ``newest``: target index → (stamp, state); ``goals``: target index → goal (d,).
    Drops are counted by that controller's node.
    """

    def __init__(self, control: LiveControl):
        node = control.node
        fleet = node.roster
        self.control = control
        self.newest = NewestStates()
        # Pose-only targets: each its filter, on its model under its regulator to its goal.
        self.estimates = EstimatedStates(self.newest)
        self.goals = {j: t.goal for j, t in enumerate(fleet.targets) if t.goal is not None}
        for j in self.goals:
            self._track(j)
        for j, member in enumerate(fleet.targets):
            model = fleet.models[member.model]
            control.subscribe_state(self.newest, j, member, model, self.estimates)
            if member.goal is None:
                channel = goal_channel(model, member.state_type, fleet.frame)
                node.create_subscription(
                    channel.msg_type, resolve_topic(member.goal_topic, node.graph_namespace),
                    lambda m, j=j, n=member.name, c=channel: self._on_goal(j, n, c, m),
                    topics.GOAL.profile)

    def _track(self, j: int):
        """A pose-only target's filter, for its goal (a new one for a new goal)."""
        node = self.control.node
        member = node.roster.targets[j]
        if member.state_type == POSE_STAMPED:
            self.estimates.track(j, target_filter(
                member, node.pricing.regulator(member.model), self.goals[j],
                self.control.policy.exponentials))

    def _on_goal(self, j, name, channel, msg):
        node = self.control.node
        old = self.goals.get(j)
        try:
            goal, _ = channel.to_state(msg, node.world_frame)
        except conv.ConversionError as err:
            node.drops.drop('bad_goal', f'{name}: {err}')
            return
        self.goals[j] = goal
        if old is None or not np.array_equal(old, goal):
            self._track(j)


class LiveSwarm:
    """Every agent's newest state, for the safety filters of one process's controllers.

    Heard through the first filtering controller (a :class:`LiveControl`) for all of them
    (one subscription per agent a process; drops counted by its node): each agent's
    newest state (:class:`core.live.NewestStates`), a pose-only agent's through its filter.
    """

    def __init__(self, control: LiveControl):
        node = control.node
        self.node, self.nodes = node, []
        fleet = node.roster
        self.models = models = [fleet.models[m] for m in fleet.agent_models]
        self.barriers = barrier_models(models)
        self.newest = NewestStates()
        self._carried_for, self._carried = None, {}
        # Pose-only agents: each its filter, under the commands of its controller when
        # it is one of this process's (:meth:`sent`), else under its safe input (what
        # :meth:`carried` assumes of every neighbour).
        self.estimates = EstimatedStates(self.newest)
        self.histories = {}
        for i, member in enumerate(fleet.agents):
            if member.state_type == POSE_STAMPED:
                self.histories[i] = CommandHistory(models[i].safe_input(),
                                                   keep=max(10.0, 4 * control.state_timeout))
                self.estimates.track(i, agent_filter(member, models[i], self.histories[i],
                                                     control.policy.exponentials))
            control.subscribe_state(self.newest, i, member, models[i], self.estimates)

    def sent(self, agent: int, acts: float, u) -> None:
        """``agent``'s controller sent ``u``, acting from ``acts`` (its filter's input)."""
        history = self.histories.get(agent)
        if history is not None:
            history.hold(acts, u)

    def carried(self, acts: float, fresh_after: float, exponentials) -> dict:
        """Agent → state at ``acts`` of every agent stamped after ``fresh_after``.

        Each carried from its stamp under zero input (x ← Φ(τ) x): its own filter keeps
        its half of every pair whatever it commands. Computed once a tick for all the
        process's controllers (they tick together).
        """
        if self._carried_for != (acts, fresh_after):
            self._carried = {}
            for i, model in enumerate(self.models):
                newest = self.newest.newest(i)
                if newest is not None and newest[0] > fresh_after:
                    Phi, _ = exponentials.zoh(model, acts - newest[0])
                    self._carried[i] = Phi @ newest[1]
            self._carried_for = (acts, fresh_after)
        return self._carried


def _live(nodes) -> list:
    """The controllers of ``nodes`` in live timing."""
    return [n for n in nodes if isinstance(n.mode, LiveControl)]


def tick_together(nodes):
    """Live timing: one timer, at the control period, ticks every controller of ``nodes``.

    On the first node's clock (with ``use_sim_time``, the world's ``/clock``). The ticks
    are the multiples k·h of the control period h on that clock: the timer starts on one
    (its callbacks then come just after each), and each tick's time is its scheduled
    multiple, not when the executor got to it. So the commands are stamped, and held
    (:class:`core.live.CommandHistory`), exactly a period apart and on the same grid in
    every process: a world that holds timed commands (sim_node ``command_timing:=stamp``)
    holds each over the interval it was designed for. Every controller commands for the
    same tick time, so the intervals its states are carried over are common and their
    exponentials computed once (:class:`core.live.Exponentials`) instead of three 6×6
    ``expm`` an agent a tick; one wake-up a period instead of one per controller.
    """
    live = _live(nodes)
    if not live:
        return
    node, period = live[0], live[0].period
    command_delay = live[0].mode.command_delay
    last = [-math.inf]                      # the newest tick commanded, k of t = k·h
    work = [0.0]                            # wall s the last tick's commands took
    timer = []

    def tick():
        now = node.now()
        if now <= 0:                        # use_sim_time, and no /clock yet
            return
        until = timer[0].time_until_next_call()
        scheduled = now if until is None else now + until * 1e-9 - period
        k = round(scheduled / period)
        if k * period > now:
            k -= 1
        # Ticks the executor missed (it ran the timer more than a period late) are
        # commanded now, the newest first kept, if their commands can still act on time
        # (tick + command_delay ahead) and there is time for them before the next tick
        # (a process too loaded to keep up would only fall further behind): a world
        # holding timed commands then holds each over its own period.
        missed = [] if last[0] == -math.inf else [
            i for i in range(last[0] + 1, k) if i * period + command_delay > now]
        if missed and work[0] > 0:
            room = int(((k + 1) * period - now) / work[0]) - 1
            missed = missed[len(missed) - max(0, min(room, len(missed))):]
        for tick_index in [*missed, k]:
            started = time.monotonic()
            for each in live:
                each.mode.tick(tick_index * period)
            work[0] = time.monotonic() - started
        last[0] = max(last[0], k)

    def start():
        if timer:                           # the periodic timer has started
            return
        starter.cancel()
        node.destroy_timer(starter)
        timer.append(node.create_timer(period, tick))

    now = node.now()
    # A timer's first call comes one period after it is made: made on a multiple of h,
    # it calls just after each (no clock yet under use_sim_time: made now).
    starter = node.create_timer(period - now % period if now > 0 else 1e-9, start)


def log_delay_margins(nodes):
    """Live timing: log each of the process's LQT designs' delay margin, once a design.

    :meth:`core.lqt.DigitalLQT.delay_margin`: how much later than assumed (the tick +
    ``command_delay``) a command may act before the loop diverges. A warning when that
    is under one control period: the world must then hold commands on time to within it
    (a timed-command world, or latency that steady).
    """
    seen = set()
    for node in _live(nodes):
        for target_model in sorted(set(node.roster.target_models)):
            key = (node.mode.member.model, target_model)
            if key in seen:
                continue
            seen.add(key)
            lqt = node.pricing.pair(*key)
            margin = lqt.delay_margin()
            delay = node.mode.command_delay
            text = (f'LQT of {lqt.pair_name} at {node.period:g} s: a command may act up to '
                    f'{margin * 1e3:.3g} ms later than its tick + command_delay '
                    f'({delay * 1e3:g} ms) before the loop diverges')
            if margin < node.period:
                node.get_logger().warning(text + ': the world must hold commands on time '
                                                 'to within that')
            else:
                node.get_logger().info(text)
