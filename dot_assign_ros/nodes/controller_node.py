# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""controller_node: one agent's digital LQT policy.

Runs in the agent's namespace (``<graph>/agent_<i>``, the graph namespace being its
parent): subscribes to its own state, its ``assigned_target`` and that target's state
and goal; once it holds its state and its target's state for the same step, and a
plan in force at that time (:func:`core.run.plan_holds`), it publishes
``u_k = −K [x − g; y − g]`` on ``cmd`` stamped with the step's time. An agent with no
target commands zero.

In ``live`` timing (parameter ``timing``) it tasks any world instead: the agent is the
fleet member named by the namespace's last token (``<graph>/cf3``); states come at any
stamp from any usual publisher (:data:`qos.STATE_LIVE`), and a timer at the control
period (one for all the controllers of a process: :func:`tick_together`; its ticks
and the commands' stamps are on the timer's schedule, exactly a period apart) takes the
newest own and target states, carries both exactly to the time its
command will act, the tick + ``command_delay`` (:class:`core.live.LiveController`: the
agent under the commands it sent, the target under its regulator), and publishes the
digital LQT command on the fleet's command topic, as the member's ``command_type``
(:class:`ros.channels.CommandPublisher`: today's types, ``TwistStamped``, full-state
setpoints, a user's adapter) in the fleet's ``frame``; with ``min_command_rate`` a steady
timer sends the held command again whenever no tick sent one within 1/rate.
An own or target state older than ``state_timeout`` gives the model's safe command
(:meth:`LinearModel.safe_input`) and a diagnostic, never a stale action.

``controller_node`` runs one agent per process (with parameter services, so
``ros2 param`` reaches it); ``controllers --agents 0 1 …`` hosts many in one
process and executor, without parameter services or rosout (5× faster to
create, and there may be hundreds).
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.utilities import remove_ros_args

from .. import msg_conversions as conv
from ..command_adapters import AdapterError
from ..core.estimation import agent_filter, EstimatedStates, target_filter
from ..core.fleet import FleetError, POSE_STAMPED
from ..core.kinds import Executor, Mode, Timing, values
from ..core.live import (closed_loop_preview, CommandHistory, Exponentials, LiveController,
                         NewestStates, propagate_agent)
from ..core.planning import check_plan, PlanError, Pricing
from ..core.run import plan_holds
from ..core.safety import (BarrierModel, FilterCounts, neighbours_of, safe_command,
                           SafetySettings, SwarmSteps)
from ..ros import parameter_schema, qos, topics
from ..ros.channels import (CommandPublisher, goal_channel, live_state_channel,
                            LiveStateIntake, offer_live_state, StateChannel, StepBuffer)
from ..ros.diagnostics import diagnostics_msg, DropCounter
from ..ros.gated_intake import PublisherGate
from ..ros.parameters import command_delay_of, declare, fleet_of_values, scenario_of
from ..ros.process import run_nodes, RunEnd
from ..ros.publisher_identity import subscribe_attributed
from ..ros.topics import resolve_topic

__all__ = ['ControllerNode', 'main', 'main_many', 'tick_together', 'log_delay_margins']


class ControllerNode(Node):
    """One agent's controller (see module docstring).

    Parameters
    ----------
    pricing : Pricing, optional
        Shared LQT designs, so controllers in one process solve each model
        pair's Riccati equation once.
    targets : LiveTargets, optional
        Live timing: the targets' states as another controller of this process hears
        them (one subscription per target a process).
    exponentials : core.live.Exponentials, optional
        Live timing: the propagation's exponentials, shared by the controllers of a
        process (they tick together: :func:`tick_together`).
    swarm : SwarmIntake, optional
        With a safety filter: every agent's state as another controller of this process
        hears it (one subscription per agent a process).
    """

    def __init__(self, pricing: Pricing | None = None, targets=None, exponentials=None,
                 swarm=None, **kwargs):
        super().__init__('controller', **kwargs)
        self.parameters = parameters = declare(self, parameter_schema.CONTROLLER)
        self.timing = Timing(parameters['timing'])
        self.world_frame = parameters['world_frame']
        if self.timing == Timing.LIVE:
            self._init_live(pricing, targets, exponentials, swarm)
            return
        self.fleet = None
        self.scenario = sc = scenario_of(parameters)
        namespace = self.get_namespace().rstrip('/').rpartition('/')[2]
        try:
            self.agent = conv.entity_index(namespace, 'agent')
        except conv.ConversionError:
            raise ValueError(f'controller namespace {self.get_namespace()!r} must be '
                             '[<graph namespace>]/agent_<index>') from None
        self.graph_namespace = topics.graph_namespace(self.get_namespace(), 1)
        if not 0 <= self.agent < sc.num_agents:
            raise ValueError(f'controller namespace {self.get_namespace()!r}: scenario '
                             f'{sc.name!r} has agents 0..{sc.num_agents - 1}')
        self.model = sc.models[sc.agent_models[self.agent]]
        if pricing is None:
            pricing = Pricing(sc.models, Mode.DIGITAL, sc.control_period)
        self.pricing = pricing
        self.pricing.prepare([sc.agent_models[self.agent]], sc.target_models)
        self.period = sc.control_period
        self.name = sc.agent_names[self.agent]
        self.drops = DropCounter(self.get_logger())
        self.channel = StateChannel(self.model)
        self.own = StepBuffer()
        self.plan = None                      # newest core Plan for this agent
        self.target_states = {}               # target → StepBuffer
        self.goals = {}
        self.target_subscriptions = {}
        self.last_step = -1
        self.commands_sent = 0

        self.cmd_pub = CommandPublisher(self, self.model, self._topic(topics.CMD, agent=self.name),
                                        topics.CMD.profile, agent=self.name)
        self.channel.subscribe(self, self._topic(self.channel.topic, entity=self.name),
                               self._on_own, qos.STATE_IN)
        # Only the assignment node may assign this agent (see sim_node's PublisherGate).
        assigned = self._topic(topics.ASSIGNED_TARGET, agent=self.name)
        subscribe_attributed(self, DiagnosticArray, assigned, self._on_plan,
                             topics.ASSIGNED_TARGET.profile, decoder='rclpy')
        self.plan_gate = PublisherGate(self, assigned, f'{self.graph_namespace}/assignment')
        self.held_plan = None         # (msg, gid) from a publisher the graph has not named
        self._init_safety(sc, swarm)

    def _init_safety(self, roster, swarm):
        """The safety filter, when the scenario or fleet has a ``safety_radius`` > 0."""
        self.safety = self.swarm = None
        self.filter_counts = FilterCounts()
        p = self.parameters
        if roster.safety_radius <= 0 or not p['safety_filter']:
            return
        self.safety = SafetySettings(roster.safety_radius, p['barrier_alpha1'],
                                     p['barrier_alpha2'], sensing_radius=p['sensing_radius']
                                     or None)
        self.barrier = BarrierModel.of(self.model)
        self.swarm = swarm if swarm is not None else SwarmIntake(self)
        self.swarm.nodes.append(self)

    def _topic(self, topic, **names) -> str:
        """A table topic's name in this controller's graph namespace."""
        return topic.resolve(self.graph_namespace, **names)

    # ----------------------------------------------------------------- inputs
    def _on_own(self, msg):
        try:
            state, stamp = self.channel.to_state(msg, self.world_frame,
                                                 f'{self.name}/base_link')
            step = conv.stamp_to_step(stamp, self.period)
        except conv.ConversionError as err:
            self.drops.drop('bad_state', str(err))
            return
        if step <= self.last_step:
            self.drops.drop('stale_stamp', f'own state for step {step}, already commanded '
                                           f'step {self.last_step}')
            return
        if self.last_step >= 0 and step > self.last_step + 1:
            self.drops.drop('future_stamp', f'own state for step {step}, next step is '
                                            f'{self.last_step + 1}')
            return
        self.own.put(step, state)
        self._try_command()

    def _on_plan(self, msg, gid):
        try:
            if isinstance(msg, conv.ConversionError):      # undecodable bytes
                raise msg
            plan, _ = conv.msg_to_plan(msg)
        except conv.ConversionError as err:
            self.drops.drop('bad_plan', str(err))
            return
        sc = self.scenario if self.fleet is None else self.fleet
        try:
            # Checked before adopting it: a plan naming a target that does not exist
            # would leave this agent without a command and the sim would mark it lost.
            check_plan(plan, sc.num_agents, sc.num_targets, sc.control_period,
                       only_agent=self.agent)
        except PlanError as err:
            self.drops.drop(err.reason, str(err))
            return
        verdict = self.plan_gate.verdict(gid)
        if verdict is None:
            self.held_plan = (msg, gid)
            return
        self.held_plan = None
        if not verdict:
            self.drops.drop('foreign_publisher', f'plan {plan.plan_id} on {self.plan_gate.topic} '
                                                 f'from {self.plan_gate.foreign[gid]}, not '
                                                 f'{self.plan_gate.expected}')
            return
        current = self.plan
        if current is not None and (plan.time, plan.plan_id) < (current.time, current.plan_id):
            return
        self.plan = plan
        target = plan.assignment.get(self.agent)
        if self.fleet is not None:
            if self.first_plan_at is None:
                self.first_plan_at = self._now()
            return                  # live: the timer commands
        if target is not None:
            self._subscribe_target(target)
        self._try_command()

    def _subscribe_target(self, target: int):
        if target in self.target_subscriptions:
            return
        sc = self.scenario
        model = sc.models[sc.target_models[target]]
        channel = StateChannel(model)
        name = sc.target_names[target]
        self.target_subscriptions[target] = (
            channel.subscribe(self, self._topic(channel.topic, entity=name),
                              lambda m: self._on_target(target, channel, m), qos.STATE_IN),
            self.create_subscription(channel.msg_type, self._topic(topics.GOAL, target=name),
                                     lambda m: self._on_goal(target, channel, m),
                                     topics.GOAL.profile))

    def _on_target(self, target, channel, msg):
        try:
            state, stamp = channel.to_state(msg, self.world_frame, f'target_{target}/base_link')
            step = conv.stamp_to_step(stamp, self.period)
        except conv.ConversionError as err:
            self.drops.drop('bad_target_state', f'target_{target}: {err}')
            return
        self.target_states.setdefault(target, StepBuffer()).put(step, state)
        self._try_command()

    def _on_goal(self, target, channel, msg):
        try:
            self.goals[target], _ = channel.to_state(msg, self.world_frame,
                                                     f'target_{target}/goal')
        except conv.ConversionError as err:
            self.drops.drop('bad_goal', f'target_{target}: {err}')
            return
        self._try_command()

    # ---------------------------------------------------------------- command
    def _try_command(self):
        if self.plan is None:
            return
        pending = [k for k in self.own.states if k > self.last_step]
        if not pending:
            return
        step = min(pending)
        x = self.own.get(step)
        t = step * self.period
        if not plan_holds(self.plan, t):
            return
        target = self.plan.assignment.get(self.agent)
        if target is None:
            u = np.zeros(self.model.input_dim)
        else:
            buffer = self.target_states.get(target)
            y = None if buffer is None else buffer.get(step)
            if y is None or target not in self.goals:
                return
            lqt = self.pricing.pair(self.scenario.agent_models[self.agent],
                                    self.scenario.target_models[target])
            u = lqt.control(x[None], y[None], self.goals[target][None])[0]
        if self.safety is not None:
            others = self.swarm.steps.neighbours(step, self.agent)
            if others is None:
                return                       # waits for every active agent's state
            result = safe_command(self.barrier, x, u, others, self.safety)
            self.filter_counts.count(result)
            u = result.command
        try:
            self.cmd_pub.publish(u, t, self._command_frame())
        except conv.ConversionError as err:
            # Finite but huge states (bad input upstream) can overflow the policy to ±inf:
            # no command for this step; the sim's loss rule decides what happens next.
            self.drops.drop('unsendable_command', f'step {step}: {err}')
        else:
            self.commands_sent += 1
        self.last_step = step
        for old in [k for k in self.own.states if k <= step]:
            del self.own.states[old]

    def _command_frame(self) -> str:
        return self.cmd_pub.frame_id(self.world_frame)

    def release_held_plan(self):
        """Decide a held plan once the graph names its publisher (timer, 0.05 s)."""
        if self.held_plan is not None:
            self._on_plan(*self.held_plan)

    def diagnostics_entry(self):
        counts = {'commands_sent': self.commands_sent, 'last_step': self.last_step}
        if self.fleet is not None:
            counts.update({f'safe_{k}': v for k, v in self.safe_commands.items()})
            counts['commands_repeated'] = self.commands_repeated
        if self.safety is not None:
            counts.update(self.filter_counts.as_values())
        counts.update(self.drops.as_values())
        return (self.get_fully_qualified_name(), f'{self.commands_sent} commands', counts)

    # ------------------------------------------------------------- live timing
    def _init_live(self, pricing, targets, exponentials, swarm):
        self.scenario = None
        self.fleet = fleet = fleet_of_values(self.parameters)
        self.name = self.get_namespace().rstrip('/').rpartition('/')[2]
        try:
            self.agent = fleet.agent_index(self.name)
        except FleetError as err:
            raise ValueError(f'controller namespace {self.get_namespace()!r}: {err} (run it '
                             'in [<graph namespace>]/<agent name>)') from None
        self.graph_namespace = topics.graph_namespace(self.get_namespace(), 1)
        self.member = fleet.agents[self.agent]
        self.model = fleet.models[self.member.model]
        if pricing is None:
            pricing = Pricing(fleet.models, Mode.DIGITAL, fleet.control_period)
        self.pricing = pricing
        self.pricing.prepare([self.member.model], fleet.target_models)
        self.state_timeout = self.parameters['state_timeout']
        self.period = fleet.control_period
        self.command_delay = command_delay_of(self.parameters, self.period)
        self.drops = DropCounter(self.get_logger())
        self.state_intake = LiveStateIntake(self, self.drops)
        self.newest = NewestStates()          # 'own' → (stamp, state)
        self.policy = LiveController(self.model, self.command_delay,
                                     keep=max(10.0, 4 * self.state_timeout),
                                     exponentials=exponentials)
        # Poses only: the state is its filter's, on the agent's model under the commands
        # this controller sent (the policy's history, held from when each acts).
        self.estimates = EstimatedStates(self.newest)
        if self.member.state_type == POSE_STAMPED:
            self.estimates.track('own', agent_filter(self.member, self.model,
                                                     self.policy.history,
                                                     self.policy.exponentials))
        self.last_warning: dict = {}           # reason → time.monotonic() of its last log
        self.plan = None
        self.held_plan = None
        self.first_plan_at = None              # node clock s the first plan came
        self.flying = False                    # whether a policy command has gone out
        self.last_step = -1
        self.commands_sent = 0
        self.safe_commands: dict = {}          # reason → count
        # The member's command type (AdapterError, a ValueError, if it cannot carry the
        # model's inputs: a user adapter's check; the built-ins are refused at load).
        try:
            self.cmd_pub = CommandPublisher(
                self, self.model, resolve_topic(self.member.command_topic,
                                                self.graph_namespace),
                topics.CMD.profile, command_type=self.member.command_type, agent=self.name,
                frame=fleet.frame)
        except AdapterError as err:
            raise ValueError(f'agents[{self.name}].command_type: {err}') from None
        self.held = None                       # (publish arguments, wall s) of the newest
        self.commands_repeated = 0
        if self.member.min_command_rate > 0:
            # A steady timer: it runs when no tick does (no /clock yet, a control period
            # longer than 1/rate, a stalled tick) and repeats the held command then.
            self.create_timer(1.0 / self.member.min_command_rate, self._keep_rate,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._live_subscribe(self.newest, 'own', self.member, self.model, self.estimates)
        # Every target's state, heard before a plan needs it (a subscription made when the
        # plan comes would leave the agent on safe commands until discovery completes).
        self.targets = targets if targets is not None else LiveTargets(self)
        assigned = self._topic(topics.ASSIGNED_TARGET, agent=self.name)
        subscribe_attributed(self, DiagnosticArray, assigned, self._on_plan,
                             topics.ASSIGNED_TARGET.profile, decoder='rclpy')
        self.plan_gate = PublisherGate(self, assigned, f'{self.graph_namespace}/assignment')
        self._init_safety(fleet, swarm)
        # No timer of its own: the process's controllers tick together (tick_together).

    def _live_subscribe(self, store, key, member, model, estimates=None):
        """``member``'s states (its poses through ``estimates``) into ``store`` at ``key``."""
        channel = live_state_channel(model, member.state_type, self.fleet.frame)
        return self.state_intake.subscribe(
            member, channel, resolve_topic(member.state_topic, self.graph_namespace),
            lambda m: self._on_live_state(store, key, member.name, channel, m, estimates),
            qos.STATE_LIVE)

    def _on_live_state(self, store, key, name, channel, msg, estimates=None):
        offer_live_state(store, key, name, channel, msg, self.world_frame, self._now(),
                         self.state_timeout, self.drops, estimates)

    def _on_live_goal(self, goals, target, name, channel, msg):
        try:
            goal, _ = channel.to_state(msg, self.world_frame)
        except conv.ConversionError as err:
            self.drops.drop('bad_goal', f'{name}: {err}')
            return
        goals[target] = goal

    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _live_tick(self, t: float):
        """Command for tick ``t`` (s on the node's clock)."""
        u, flown = self._live_command(t)
        if self.safety is not None:
            filtered = self._live_filter(t, u)
            if not np.array_equal(filtered, u):
                flown = None                     # the look-ahead was of the policy's u
            u = filtered
        state = flown[2] if flown is not None else self._predicted(t)
        if state is None and self.cmd_pub.needs_state:
            self.drops.drop('no_state_for_command', f't = {t:.6f} s: no state of '
                                                    f'{self.name} heard yet')
            return
        preview = () if flown is None or not self.cmd_pub.preview_steps else \
            closed_loop_preview(*flown, self.cmd_pub.preview_steps, self.policy.exponentials)
        sent = (u, t, self._command_frame(), state, preview)
        try:
            self.cmd_pub.publish(*sent)
        except conv.ConversionError as err:
            self.drops.drop('unsendable_command', f't = {t:.6f} s: {err}')
            u = self.model.safe_input()
            sent = (u, t, self._command_frame(), state, ())
            self.cmd_pub.publish(*sent)
        self.policy.sent(t, u)
        if self.swarm is not None:
            self.swarm.sent(self.agent, t + self.command_delay, u)
        self.held = (sent, time.monotonic())
        self.commands_sent += 1
        self.last_step = int(t / self.period)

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
        wall = time.monotonic()
        if self.held is not None and wall - self.held[1] < 1.0 / self.member.min_command_rate:
            return
        if self.held is not None:
            sent = self.held[0]
        else:
            t = math.floor(max(0.0, self._now()) / self.period) * self.period
            state = self._predicted(t)
            if state is None and self.cmd_pub.needs_state:
                return
            sent = (self.model.safe_input(), t, self._command_frame(), state, ())
        try:
            self.cmd_pub.publish(*sent)
        except conv.ConversionError as err:
            self.drops.drop('unsendable_command', f'repeat at t = {sent[1]:.6f} s: {err}')
            return
        self.held = (sent, wall)
        self.commands_repeated += 1

    def _live_command(self, t: float):
        """(u, flown) at ``t``: the policy on the states carried to t, else the safe one.

        ``flown``: (lqt, regulator, x, y, goal) the policy decided on, or None.
        """
        plan = self.plan
        target = None if plan is None or not plan_holds(plan, t) else \
            plan.assignment.get(self.agent)
        if target is None:
            return self.model.safe_input(), None  # no target: hold still (as in lockstep)
        own, other = self.newest.newest('own'), self.targets.newest.newest(target)
        name = self.fleet.targets[target].name
        for reason, missing in (('no_state', own is None), ('no_target_state', other is None),
                                ('no_goal', target not in self.targets.goals)):
            if missing:
                return self._safe(reason, f'{reason.replace("_", " ")} (target {name})'), None
        for reason, (stamp, _), who in (('stale_state', own, self.name),
                                        ('stale_target_state', other, name)):
            if t - stamp > self.state_timeout:
                return self._safe(reason, f'state of {who} is {t - stamp:.3f} s old '
                                          f'(state_timeout {self.state_timeout} s)'), None
        if not self.flying:
            # The first policy command waits for states measured since the first plan came:
            # a world that held its robots still until tasked (sim_node's live world) said
            # so in the states before, and carried forward they would move.
            if min(own[0], other[0]) < self.first_plan_at:
                self.safe_commands['awaiting_state_after_plan'] = \
                    self.safe_commands.get('awaiting_state_after_plan', 0) + 1
                return self.model.safe_input(), None
            self.flying = True
        target_model = self.fleet.target_models[target]
        lqt = self.pricing.pair(self.member.model, target_model)
        regulator = self.pricing.regulator(target_model)
        goal = np.asarray(self.targets.goals[target], dtype=float)
        x, y = self.policy.carried(t, regulator, own, other, goal)
        return lqt.control(x[None], y[None], goal[None])[0], (lqt, regulator, x, y, goal)

    def _live_filter(self, t: float, u):
        """``u`` through the safety filter at the time it will act, t + command_delay.

        The agent is carried there under the commands it sent (as its policy is), the
        others from their newest fresh states under zero input: each enforces its own half
        of every pair (:mod:`core.safety`), so their commands are theirs to keep apart.
        Without a fresh own state there is nothing to filter from: ``u`` is the safe command.
        """
        own = self.newest.newest('own')
        if own is None or t - own[0] > self.state_timeout:
            return u
        acts = t + self.command_delay
        x = propagate_agent(self.model, own[1], own[0], acts, self.policy.history,
                            self.policy.exponentials)
        carried = self.swarm.carried(acts, t - self.state_timeout, self.policy.exponentials)
        others = neighbours_of(self.swarm.barriers,
                               {i: y for i, y in carried.items() if i != self.agent}, self.agent)
        result = safe_command(self.barrier, x, u, others, self.safety)
        self.filter_counts.count(result)
        return result.command

    def _safe(self, reason: str, detail: str):
        n = self.safe_commands[reason] = self.safe_commands.get(reason, 0) + 1
        # Throttled here: rclpy's throttle_duration_sec inspects the caller's frame on
        # every call, which cost a third of a loaded controllers process at 50 Hz.
        now = time.monotonic()
        if now - self.last_warning.get(reason, -math.inf) >= 1.0:
            self.last_warning[reason] = now
            self.get_logger().warning(f'safe command ({reason}, #{n}): {detail}')
        return self.model.safe_input()


class LiveTargets:
    """Every fleet target's newest state and goal (file or latched topic).

    Heard through one controller node for all the controllers of its process.

    ``newest``: target index → (stamp, state); ``goals``: target index → goal (d,).
    Drops are counted by that node.
    """

    def __init__(self, node: ControllerNode):
        fleet = node.fleet
        self.node = node
        self.newest = NewestStates()
        # Pose-only targets: each its filter, on its model under its regulator to its goal.
        self.estimates = EstimatedStates(self.newest)
        self.goals = {j: t.goal for j, t in enumerate(fleet.targets) if t.goal is not None}
        for j in self.goals:
            self._track(j)
        for j, member in enumerate(fleet.targets):
            model = fleet.models[member.model]
            node._live_subscribe(self.newest, j, member, model, self.estimates)
            if member.goal is None:
                channel = goal_channel(model, member.state_type, fleet.frame)
                node.create_subscription(
                    channel.msg_type, resolve_topic(member.goal_topic, node.graph_namespace),
                    lambda m, j=j, n=member.name, c=channel: self._on_goal(j, n, c, m),
                    topics.GOAL.profile)

    def _track(self, j: int):
        """A pose-only target's filter, for its goal (a new one for a new goal)."""
        member = self.node.fleet.targets[j]
        if member.state_type == POSE_STAMPED:
            self.estimates.track(j, target_filter(
                member, self.node.pricing.regulator(member.model), self.goals[j],
                self.node.policy.exponentials))

    def _on_goal(self, j, name, channel, msg):
        old = self.goals.get(j)
        self.node._on_live_goal(self.goals, j, name, channel, msg)
        goal = self.goals.get(j)
        if goal is not None and (old is None or not np.array_equal(old, goal)):
            self._track(j)


class SwarmIntake:
    """Every agent's state, for the safety filters of one process's controllers.

    Heard through the first filtering controller node for all of them (one subscription
    per agent a process; drops counted by that node as ``bad_neighbour_state`` …).
    Lockstep: states by step and the world's active set of each step (``sim/status``) in
    :class:`core.safety.SwarmSteps`; a step made complete commands every waiting node.
    Live: each agent's newest state (:class:`core.live.NewestStates`).
    """

    def __init__(self, node: ControllerNode):
        self.node, self.nodes = node, []
        roster = node.scenario if node.fleet is None else node.fleet
        models = [roster.models[m] for m in roster.agent_models]
        barriers = {m.name: BarrierModel.of(m) for m in models}
        self.barriers = [barriers[m.name] for m in models]
        self.models = models
        if node.fleet is not None:
            self.newest = NewestStates()
            self._carried_for, self._carried = None, {}
            # Pose-only agents: each its filter, under the commands of its controller when
            # it is one of this process's (:meth:`sent`), else under its safe input (what
            # :meth:`carried` assumes of every neighbour).
            self.estimates = EstimatedStates(self.newest)
            self.histories = {}
            for i, member in enumerate(node.fleet.agents):
                if member.state_type == POSE_STAMPED:
                    self.histories[i] = CommandHistory(models[i].safe_input(),
                                                       keep=max(10.0, 4 * node.state_timeout))
                    self.estimates.track(i, agent_filter(member, models[i], self.histories[i],
                                                         node.policy.exponentials))
                node._live_subscribe(self.newest, i, member, models[i], self.estimates)
            return
        self.steps = SwarmSteps(self.barriers)
        for i, name in enumerate(roster.agent_names):
            channel = StateChannel(models[i])
            channel.subscribe(node, node._topic(channel.topic, entity=name),
                              lambda m, i=i, c=channel: self._on_state(i, c, m), qos.STATE_IN)
        node.create_subscription(DiagnosticArray, node._topic(topics.SIM_STATUS),
                                 self._on_status, topics.SIM_STATUS.profile)

    def sent(self, agent: int, acts: float, u) -> None:
        """Live: ``agent``'s controller sent ``u``, acting from ``acts`` (its filter's input)."""
        history = self.histories.get(agent) if self.node.fleet is not None else None
        if history is not None:
            history.hold(acts, u)

    def _on_state(self, agent: int, channel, msg):
        node = self.node
        try:
            state, stamp = channel.to_state(msg, node.world_frame,
                                            f'{node.scenario.agent_names[agent]}/base_link')
            step = conv.stamp_to_step(stamp, node.period)
        except conv.ConversionError as err:
            node.drops.drop('bad_neighbour_state', f'agent {agent}: {err}')
            return
        if self.steps.put_state(step, agent, state):
            self._command()

    def _on_status(self, msg):
        try:
            status = conv.msg_to_sim_status(msg)
        except conv.ConversionError as err:
            self.node.drops.drop('bad_status', str(err))
            return
        if self.steps.put_active(status.step, status.active_agents()):
            self._command()

    def _command(self):
        for node in self.nodes:
            node._try_command()

    def carried(self, acts: float, fresh_after: float, exponentials) -> dict:
        """Live: agent → state at ``acts`` of every agent stamped after ``fresh_after``.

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
    live = [n for n in nodes if n.fleet is not None]
    if not live:
        return
    node, period = live[0], live[0].period
    last = [-math.inf]                      # the newest tick commanded, k of t = k·h
    work = [0.0]                            # wall s the last tick's commands took
    timer = []

    def tick():
        now = node._now()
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
            i for i in range(last[0] + 1, k) if i * period + node.command_delay > now]
        if missed and work[0] > 0:
            room = int(((k + 1) * period - now) / work[0]) - 1
            missed = missed[len(missed) - max(0, min(room, len(missed))):]
        for tick_index in [*missed, k]:
            started = time.monotonic()
            for each in live:
                each._live_tick(tick_index * period)
            work[0] = time.monotonic() - started
        last[0] = max(last[0], k)

    def start():
        if timer:                           # the periodic timer has started
            return
        starter.cancel()
        node.destroy_timer(starter)
        timer.append(node.create_timer(period, tick))

    now = node._now()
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
    for node in nodes:
        if node.fleet is None:
            continue
        for target_model in sorted(set(node.fleet.target_models)):
            key = (node.member.model, target_model)
            if key in seen:
                continue
            seen.add(key)
            lqt = node.pricing.pair(*key)
            margin = lqt.delay_margin()
            text = (f'LQT of {lqt.pair_name} at {node.period:g} s: a command may act up to '
                    f'{margin * 1e3:.3g} ms later than its tick + command_delay '
                    f'({node.command_delay * 1e3:g} ms) before the loop diverges')
            if margin < node.period:
                node.get_logger().warning(text + ': the world must hold commands on time '
                                                 'to within that')
            else:
                node.get_logger().info(text)


def _publish_diagnostics(publisher, nodes):
    # Stamped in sim time like the graph's other messages: the time of the newest step
    # commanded (the controllers keep no /clock subscription, one per node, for it).
    step = max(0, max(n.last_step for n in nodes))
    stamp = (conv.to_stamp(step * nodes[0].period) if nodes[0].fleet is None
             else nodes[0].get_clock().now().to_msg())
    entries = [n.diagnostics_entry() for n in nodes]
    for n in nodes:
        # A second publisher on a state topic gets a status of its own.
        if n.fleet is not None:
            entries += n.state_intake.diagnostics_entries(n.get_fully_qualified_name())
    publisher.publish(diagnostics_msg(stamp, entries))


def main(args=None):
    """One controller; set its agent with the namespace: ``-r __ns:=/agent_3``."""
    run_end = []

    def build(nodes):
        node = ControllerNode()
        nodes.append(node)
        tick_together(nodes)
        log_delay_margins(nodes)
        _publish_diagnostics_every_second(nodes)
        run_end.append(RunEnd(node, node.graph_namespace))
        node.get_logger().info(f'controller of {node.name} ({node.model.name}, '
                               f'{node.timing})')
    return run_nodes('controller_node', build, args, done=lambda nodes: any(run_end))


def main_many(args=None):
    """Many controllers in one process: ``controllers --agents 0 1 2 [--executor events]``."""
    argv = sys.argv if args is None else args
    parser = argparse.ArgumentParser(prog='controllers', description=main_many.__doc__)
    parser.add_argument('--agents', type=_agent_name, nargs='+', required=True,
                        help='agents to host: indices (agent_<i>) or fleet names')
    parser.add_argument('--executor', choices=values(Executor), default=Executor.EVENTS,
                        help='rclpy executor (default: events, rclpy.experimental.'
                             'EventsExecutor)')
    parser.add_argument('--namespace', default='',
                        help="the graph's namespace (default: the root); each controller "
                             'runs in <namespace>/agent_<i>')
    options = parser.parse_args(remove_ros_args(argv)[1:])

    def build(nodes):
        pricing = None       # one Pricing (one Riccati solve per model pair) for all
        targets = None       # live: one subscription per target for all
        swarm = None         # safety filter: one subscription per agent for all
        exponentials = Exponentials()       # live: the tick's intervals, common to all
        for i in options.agents:
            # Parameter services and /rosout on every one of many nodes would multiply
            # start-up time (about 5x); the process's nodes share one set of parameters.
            node = ControllerNode(pricing=pricing, targets=targets, exponentials=exponentials,
                                  swarm=swarm,
                                  namespace=f'{topics.graph_namespace(options.namespace)}'
                                            f'/{i}',
                                  start_parameter_services=False, enable_rosout=False)
            pricing = node.pricing
            targets = getattr(node, 'targets', None)
            swarm = node.swarm
            nodes.append(node)
        tick_together(nodes)
        log_delay_margins(nodes)
        _publish_diagnostics_every_second(nodes)
        run_end.append(RunEnd(nodes[0], nodes[0].graph_namespace))
        nodes[0].get_logger().info(f'hosting {len(nodes)} controllers: agents '
                                   f'{options.agents} ({options.executor} executor)')
    run_end = []
    return run_nodes('controllers', build, argv, executor=options.executor,
                     done=lambda nodes: any(run_end))


def _agent_name(text: str) -> str:
    """``3`` → ``agent_3`` (a scenario's agent); any other ROS name token as it is."""
    return f'agent_{int(text)}' if text.isdigit() else text


def _publish_diagnostics_every_second(nodes):
    diagnostics = nodes[0].create_publisher(DiagnosticArray, topics.DIAGNOSTICS.name,
                                            topics.DIAGNOSTICS.profile)
    nodes[0].create_timer(1.0, lambda: _publish_diagnostics(diagnostics, nodes))
    nodes[0].create_timer(0.05, lambda: _release_held_plans(nodes))


def _release_held_plans(nodes):
    for node in nodes:
        node.release_held_plan()


if __name__ == '__main__':
    sys.exit(main_many() if '--agents' in sys.argv else main())
