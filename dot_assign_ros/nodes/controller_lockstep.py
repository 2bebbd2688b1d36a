# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""controller_node's lockstep timing: one command a step, once the step's inputs are in.

The agent is the scenario's ``agent_<i>``, the node's namespace's last token. It holds its
own state and its target's state by step (``StepBuffer``); once it holds its state for a
step, its target's state for the same step and that target's goal, and a plan in force
then, it publishes ``u_k = −K [x − g; y − g]`` on ``cmd`` stamped with the step's time
(what to command: :func:`core.commanding.decide_command`, which waits for any of them;
no target: the model's safe command, zero). With a safety filter it also waits for every
active agent's state of the step (:class:`LockstepSwarm`).
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray

from .. import msg_conversions as conv
from ..core.commanding import Act, decide_command
from ..core.kinds import Timing
from ..core.safety import barrier_models, safe_command, SwarmSteps
from ..ros import qos, topics
from ..ros.channels import CommandPublisher, StateChannel, StepBuffer
from ..ros.parameters import scenario_of

__all__ = ['LockstepControl', 'LockstepSwarm']


class LockstepControl:
    """The lockstep timing of ``node`` (a :class:`controller_node.ControllerNode`).

    Parameters
    ----------
    node : ControllerNode
        Its roster (a Scenario), agent, model and plan are set; this adds the command
        publisher and the state subscriptions.
    **shared
        What the live timing shares across a process's controllers; not used here.
    """

    #: The ``timing`` it is (:data:`controller_node.TIMINGS`).
    timing = Timing.LOCKSTEP
    #: A missing input is waited for (:func:`core.commanding.decide_command`).
    waits = True

    @staticmethod
    def roster_of(parameters: dict):
        """The Scenario the node's parameters name."""
        return scenario_of(parameters)

    @staticmethod
    def agent_of(node, scenario) -> tuple:
        """(index, name) of the scenario's agent ``agent_<i>`` the namespace names."""
        namespace = node.get_namespace().rstrip('/').rpartition('/')[2]
        try:
            agent = conv.entity_index(namespace, 'agent')
        except conv.ConversionError:
            raise ValueError(f'controller namespace {node.get_namespace()!r} must be '
                             '[<graph namespace>]/agent_<index>') from None
        if not 0 <= agent < scenario.num_agents:
            raise ValueError(f'controller namespace {node.get_namespace()!r}: scenario '
                             f'{scenario.name!r} has agents 0..{scenario.num_agents - 1}')
        return agent, scenario.agent_names[agent]

    @classmethod
    def serve(cls, nodes) -> None:
        """A process's lockstep controllers: each commands from its own callbacks."""

    def __init__(self, node, **shared):
        self.node = node
        self.channel = StateChannel(node.model)
        self.own = StepBuffer()
        self.target_states = {}               # target → StepBuffer
        self.goals = {}
        self.target_subscriptions = {}
        self.cmd_pub = CommandPublisher(node, node.model,
                                        node.topic(topics.CMD, agent=node.name),
                                        topics.CMD.profile, agent=node.name)
        self.channel.subscribe(node, node.topic(self.channel.topic, entity=node.name),
                               self._on_own, qos.STATE_IN)

    def shared(self) -> dict:
        """What the next controller of this process may share (nothing of the timing's)."""
        return {}

    def swarm_intake(self):
        """Every agent's state by step, for the safety filters of this process."""
        return LockstepSwarm(self.node)

    # ----------------------------------------------------------------- inputs
    def _on_own(self, msg):
        node = self.node
        try:
            state, stamp = self.channel.to_state(msg, node.world_frame,
                                                 f'{node.name}/base_link')
            step = conv.stamp_to_step(stamp, node.period)
        except conv.ConversionError as err:
            node.drops.drop('bad_state', str(err))
            return
        if step <= node.last_step:
            node.drops.drop('stale_stamp', f'own state for step {step}, already commanded '
                                           f'step {node.last_step}')
            return
        if node.last_step >= 0 and step > node.last_step + 1:
            node.drops.drop('future_stamp', f'own state for step {step}, next step is '
                                            f'{node.last_step + 1}')
            return
        self.own.put(step, state)
        self.try_command()

    def adopted(self, plan):
        """A new plan: hear its target's state and goal, and command if the step is ready."""
        target = plan.assignment.get(self.node.agent)
        if target is not None:
            self._subscribe_target(target)
        self.try_command()

    def _subscribe_target(self, target: int):
        if target in self.target_subscriptions:
            return
        node = self.node
        sc = node.roster
        model = sc.models[sc.target_models[target]]
        channel = StateChannel(model)
        name = sc.target_names[target]
        self.target_subscriptions[target] = (
            channel.subscribe(node, node.topic(channel.topic, entity=name),
                              lambda m: self._on_target(target, channel, m), qos.STATE_IN),
            node.create_subscription(channel.msg_type, node.topic(topics.GOAL, target=name),
                                     lambda m: self._on_goal(target, channel, m),
                                     topics.GOAL.profile))

    def _on_target(self, target, channel, msg):
        node = self.node
        try:
            state, stamp = channel.to_state(msg, node.world_frame, f'target_{target}/base_link')
            step = conv.stamp_to_step(stamp, node.period)
        except conv.ConversionError as err:
            node.drops.drop('bad_target_state', f'target_{target}: {err}')
            return
        self.target_states.setdefault(target, StepBuffer()).put(step, state)
        self.try_command()

    def _on_goal(self, target, channel, msg):
        try:
            self.goals[target], _ = channel.to_state(msg, self.node.world_frame,
                                                     f'target_{target}/goal')
        except conv.ConversionError as err:
            self.node.drops.drop('bad_goal', f'target_{target}: {err}')
            return
        self.try_command()

    # ---------------------------------------------------------------- command
    def try_command(self):
        """Command the oldest step not yet commanded, if its inputs are all in."""
        node = self.node
        pending = [k for k in self.own.states if k > node.last_step]
        if not pending:
            return
        step = min(pending)
        x = self.own.get(step)
        t = step * node.period

        def target_state(target):
            buffer = self.target_states.get(target)
            y = None if buffer is None else buffer.get(step)
            return None if y is None else (t, y)

        decision = decide_command(node.model, node.plan, node.agent, t, (t, x), target_state,
                                  self.goals.get, waits=self.waits)
        if decision.act is Act.WAIT:
            return
        u = decision.u
        if decision.act is Act.POLICY:
            sc = node.roster
            lqt = node.pricing.pair(sc.agent_models[node.agent],
                                    sc.target_models[decision.target])
            u = lqt.control(x[None], decision.target_state[1][None], decision.goal[None])[0]
        if node.safety is not None:
            others = node.swarm.steps.neighbours(step, node.agent)
            if others is None:
                return                       # waits for every active agent's state
            result = safe_command(node.barrier, x, u, others, node.safety)
            node.filter_counts.count(result)
            u = result.command
        try:
            self.cmd_pub.publish(u, t, self.command_frame())
        except conv.ConversionError as err:
            # Finite but huge states (bad input upstream) can overflow the policy to ±inf:
            # no command for this step; the sim's loss rule decides what happens next.
            node.drops.drop('unsendable_command', f'step {step}: {err}')
        else:
            node.commands_sent += 1
        node.last_step = step
        for old in [k for k in self.own.states if k <= step]:
            del self.own.states[old]

    def command_frame(self) -> str:
        return self.cmd_pub.frame_id(self.node.world_frame)

    # ------------------------------------------------------------ diagnostics
    def diagnostic_counts(self) -> dict:
        return {}

    def diagnostics_stamp(self, step: int):
        """Sim time, like the graph's other messages: the newest step commanded.

        (The controllers keep no ``/clock`` subscription, one per node, for it.)
        """
        return conv.to_stamp(step * self.node.period)

    def intake_entries(self) -> list:
        return []


class LockstepSwarm:
    """Every agent's state by step, for the safety filters of one process's controllers.

    Heard through the first filtering controller node for all of them (one subscription
    per agent a process; drops counted by that node as ``bad_neighbour_state`` …): states
    by step and the world's active set of each step (``sim/status``) in
    :class:`core.safety.SwarmSteps`; a step made complete commands every waiting node.
    """

    def __init__(self, node):
        self.node, self.nodes = node, []
        roster = node.roster
        self.models = [roster.models[m] for m in roster.agent_models]
        self.barriers = barrier_models(self.models)
        self.steps = SwarmSteps(self.barriers)
        for i, name in enumerate(roster.agent_names):
            channel = StateChannel(self.models[i])
            channel.subscribe(node, node.topic(channel.topic, entity=name),
                              lambda m, i=i, c=channel: self._on_state(i, c, m), qos.STATE_IN)
        node.create_subscription(DiagnosticArray, node.topic(topics.SIM_STATUS),
                                 self._on_status, topics.SIM_STATUS.profile)

    def _on_state(self, agent: int, channel, msg):
        node = self.node
        try:
            state, stamp = channel.to_state(msg, node.world_frame,
                                            f'{node.roster.agent_names[agent]}/base_link')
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
            node.mode.try_command()
