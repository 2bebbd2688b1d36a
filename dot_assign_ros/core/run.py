# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The rules of a run, each written once.

Used by the reference simulator, ``sim_node``, ``assignment_node``, the controllers, the bag
analysis and the runner alike.

* :func:`plan_holds` — a plan is in force at t from its ``time`` until ``valid_until``;
* :class:`PlanLedger` — the plans a world has received, the one in force at t, adopting
  it, switches over the agents still active, the assignment compute time;
* :class:`ReplanSchedule` — when the planner must plan (the re-plan triggers; in live
  timing :meth:`ReplanSchedule.live_reason`);
* :class:`LiveRoster` — in live timing, who is in the world: heard, lost when silent,
  rejoining, appearing; when the first plan may be made;
* :class:`LossRule` — an active agent whose command is overdue is lost;
* :func:`optimal_plan` — the predicted optimum Σ C[i, σ*(i)] at the start;
* :class:`RunEvent`, :class:`RunSummary` — what a run reports, one schema for all.

Exact cost accounting is :func:`dot_assign_ros.core.world.interval_costs`; the loop every
world runs these rules in (building the world, the optimum once, adopting, stepping, the
summary) is :class:`dot_assign_ros.core.run_loop.RunLoop`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import math

from .kinds import EntityStatus, EventKind, Policy
from .planning import count_switches, make_plan, Plan, PlanOptions, Pricing

__all__ = ['time_tolerance', 'plan_holds', 'PlanLedger', 'ReplanSchedule', 'LossRule',
           'StallWatch', 'LiveRoster', 'positive_seconds_problem',
           'optimal_plan', 'RunEvent', 'apply_scheduled_events',
           'RunSummary', 'separation_fields']


def time_tolerance(t: float) -> float:
    """Tolerance (s) of sim-time comparisons at time t: steps are k·h in floating point."""
    return 1e-9 * max(1.0, abs(t))


def plan_holds(plan: Plan, t: float) -> bool:
    """Whether ``plan`` may be in force at sim time ``t``: time ≤ t < valid_until."""
    eps = time_tolerance(t)
    return plan.time <= t + eps and t < plan.valid_until - eps


class PlanLedger:
    """The plans a world has received and the one it flies.

    The plan in force at t is the newest received plan (by ``time``, then ``plan_id``)
    that holds at t (:func:`plan_holds`). Adopting a new one counts the agents, among
    those still active, whose target changed (``switches``) and adds its compute time
    (``assignment_time``).
    """

    def __init__(self):
        self.received: dict = {}          # plan_id → (plan, payload)
        self.current: Plan | None = None
        self.adopted: list = []           # (sim time adopted, plan), in order
        self.switches = 0
        self.assignment_time = 0.0

    def receive(self, plan: Plan, payload=None) -> None:
        """Keep ``plan`` (and whatever ``payload`` the caller wants back on adoption)."""
        self.received[plan.plan_id] = (plan, payload)

    def in_force(self, t: float):
        """(plan, payload) in force at ``t``, or None."""
        best = None
        for plan, payload in self.received.values():
            if plan_holds(plan, t) and (best is None or (plan.time, plan.plan_id)
                                        > (best[0].time, best[0].plan_id)):
                best = (plan, payload)
        return best

    def adopt(self, plan: Plan, t: float, active_agents) -> bool:
        """Make ``plan`` the one flown from ``t``; False if it already is."""
        if self.current is not None and plan.plan_id == self.current.plan_id:
            return False
        if self.current is not None:
            active = set(active_agents)
            self.switches += count_switches(
                {a: j for a, j in self.current.assignment.items() if a in active},
                {a: j for a, j in plan.assignment.items() if a in active})
        self.current = plan
        self.adopted.append((t, plan))
        self.assignment_time += plan.compute_time
        # Only plans at least as new can still come into force.
        self.received = {k: v for k, v in self.received.items() if v[0].time >= plan.time}
        return True

    def adopt_in_force(self, t: float, active_agents):
        """Adopt the plan in force at ``t`` if it is new; (plan, payload, adopted) or None."""
        found = self.in_force(t)
        if found is None:
            return None
        plan, payload = found
        return plan, payload, self.adopt(plan, t, active_agents)

    @property
    def plans(self) -> int:
        return len(self.adopted)

    def assignment(self, agent_status) -> dict:
        """Agent → target of the plan in force, for the agents still active."""
        if self.current is None:
            return {}
        return {a: j for a, j in self.current.assignment.items()
                if agent_status[a] == EntityStatus.ACTIVE}


class ReplanSchedule:
    """When a planner plans: at the start, at an unforeseen event, and on a period.

    The period (``emd`` only) is every ``replan_steps`` steps.

    An unforeseen event is a planned agent lost or removed, an active target the plan
    did not cover (one appeared), or an active agent whose target is no longer active
    (captured by an agent that shared it). A capture of an agent's own target is not
    one: the pair simply leaves.
    """

    def __init__(self, policy: str, replan_steps: int):
        self.policy = Policy(policy)
        self.replan_steps = int(replan_steps)
        self._checked = None          # (plan, statuses, unforeseen) of the last reason()

    def valid_until(self, time_s: float, period: float,
                    next_event_time: float = math.inf) -> float:
        """Sim time until which a plan made at ``time_s`` holds.

        The next scheduled event, and for ``emd`` the next re-plan period.
        """
        until = math.inf if self.policy == Policy.DYN else time_s + self.replan_steps * period
        return min(until, next_event_time)

    @staticmethod
    def awaits_recovery(step: int, current: Plan | None, waited: float,
                        recovery_timeout: float) -> bool:
        """Whether a planner started mid-run must not plan yet.

        With no plan in force at a step > 0 it gives the sim's latched plan (the one in
        force, which it recovers) ``recovery_timeout`` s to arrive; ``waited`` s have passed
        since it first heard the sim's status.
        """
        return current is None and step > 0 and waited < recovery_timeout

    @staticmethod
    def unforeseen(plan: Plan, agent_status, target_status) -> bool:
        """Whether an unforeseen event (see the class docstring) left ``plan`` behind."""
        if any(agent_status[i] in (EntityStatus.LOST, EntityStatus.REMOVED)
               for i in plan.agents):
            return True
        covered = set(plan.targets)
        if any(s == EntityStatus.ACTIVE and j not in covered
               for j, s in enumerate(target_status)):
            return True
        return any(agent_status[i] == EntityStatus.ACTIVE
                   and target_status[j] != EntityStatus.ACTIVE
                   for i, j in plan.assignment.items())

    def reason(self, step: int, time_s: float, plan: Plan | None, agent_status,
               target_status) -> str:
        """Why a plan is due at this step ('' if none is).

        'start', 'event', 'expired', 'period'.
        """
        if plan is None:
            return 'start'
        # Asked every step, and the statuses rarely change: the last answer is kept.
        statuses = (tuple(agent_status), tuple(target_status))
        checked = self._checked
        if checked is None or checked[0] is not plan or checked[1] != statuses:
            checked = self._checked = (plan, statuses,
                                       self.unforeseen(plan, agent_status, target_status))
        if checked[2]:
            return 'event'
        if time_s >= plan.valid_until - time_tolerance(time_s):
            return 'expired'
        if self.policy == Policy.EMD and step % self.replan_steps == 0:
            return 'period'
        return ''

    def live_reason(self, time_s: float, period: float, plan: Plan | None, agent_status,
                    target_status) -> str:
        """Why a plan is due at ``time_s`` in live timing ('' if none is).

        'start', 'event' (:meth:`unforeseen`, or an active agent the plan does not cover: one that
        rejoined or was first heard), 'period' (``emd``: ``replan_steps`` periods after the plan).

        Live plans hold until replaced (``valid_until`` = inf): the world does not wait for
        the next plan, so a plan that expired would leave the agents without one.
        """
        if plan is None:
            return 'start'
        covered = set(plan.agents)
        if self.unforeseen(plan, agent_status, target_status) or any(
                s == EntityStatus.ACTIVE and i not in covered
                for i, s in enumerate(agent_status)):
            return 'event'
        due = plan.time + self.replan_steps * period
        if self.policy == Policy.EMD and time_s >= due - time_tolerance(due):
            return 'period'
        return ''


class StallWatch:
    """A checker's own stalls, from the gaps between its looks at a clock.

    A look more than ``max_gap`` s after the previous one means the checker itself was not
    running (its process or the machine stalled): what arrived meanwhile waits in its
    queues, unread, so the gap must not count as anyone's silence.
    """

    def __init__(self, max_gap: float = math.inf):
        if not max_gap > 0:
            raise ValueError(f'max_check_gap must be > 0, got {max_gap}')
        self.max_gap = float(max_gap)
        self.unobserved = 0.0           # s of stalls seen so far
        self.last = None                # the previous look (s)

    def look(self, now: float) -> float:
        """A look at ``now`` (s); the stall it ends (s), 0 if none.

        A clock that steps back (a reset sim time) is no stall.
        """
        gap = 0.0 if self.last is None else now - self.last
        self.last = now
        if gap <= self.max_gap:
            return 0.0
        self.unobserved += gap
        return gap


class LiveRoster:
    """Who is in a live world, from when each entity was last heard (its newest stamp).

    Every entity starts ``pending`` (never heard). Heard within ``timeout`` s of now it is
    ``active``; an active one silent for longer is ``lost`` and comes back ``active`` when
    heard again (an agent rejoins; a target reappears). :meth:`update` returns the
    changes as :class:`RunEvent` s; :meth:`ReplanSchedule.live_reason` turns them into
    re-plans.

    The first plan (:meth:`first_plan`) waits for every entity to be heard (:meth:`ready`)
    and for every active agent's controller to have commanded, or for ``plan_deadline`` s
    after ``start``, then plans over those heard (at least one agent and one target).

    An update whose wall-clock look comes more than ``max_check_gap`` s after the previous
    one follows the node's own stall (:class:`StallWatch`): the states that arrived
    meanwhile are still queued, so it loses no one; the next update judges.
    """

    def __init__(self, num_agents: int, num_targets: int, timeout: float,
                 plan_deadline: float, start: float, max_check_gap: float = math.inf):
        for name, value in (('agent_timeout', timeout), ('plan_deadline', plan_deadline)):
            problem = positive_seconds_problem(name, value)
            if problem:
                raise ValueError(problem)
        self.timeout = float(timeout)
        self.deadline = float(start) + float(plan_deadline)
        self.agent_status = [EntityStatus.PENDING] * num_agents
        self.target_status = [EntityStatus.PENDING] * num_targets
        self.agent_heard = [-math.inf] * num_agents
        self.target_heard = [-math.inf] * num_targets
        self.stalls = StallWatch(max_check_gap)

    def heard(self, kind: str, index: int, stamp: float) -> None:
        """``kind`` ('agent' or 'target') ``index`` sent a state stamped ``stamp`` s."""
        heard = self.agent_heard if kind == 'agent' else self.target_heard
        heard[index] = max(heard[index], float(stamp))

    def update(self, now: float, wall: float | None = None) -> list:
        """Apply silences and returns at ``now``; the events, in index order.

        ``wall``: the wall clock (s, monotonic) at this look, for the stall rule.
        """
        stalled = wall is not None and self.stalls.look(wall) > 0
        events = []
        for kind, status, heard in (('agent', self.agent_status, self.agent_heard),
                                    ('target', self.target_status, self.target_heard)):
            for k, last in enumerate(heard):
                fresh = now - last <= self.timeout
                entity = {kind: k}
                if status[k] == EntityStatus.ACTIVE and not fresh and not stalled:
                    status[k] = EntityStatus.LOST
                    events.append(RunEvent(EventKind.LOST, now, **entity))
                elif status[k] != EntityStatus.ACTIVE and fresh:
                    status[k] = EntityStatus.ACTIVE
                    events.append(RunEvent(EventKind.APPEARED, now, **entity))
        return events

    def active(self, kind: str) -> list:
        status = self.agent_status if kind == 'agent' else self.target_status
        return [k for k, s in enumerate(status) if s == EntityStatus.ACTIVE]

    def missing(self, kind: str) -> list:
        """Indices of ``kind`` not active (never heard, or silent)."""
        status = self.agent_status if kind == 'agent' else self.target_status
        return [k for k, s in enumerate(status) if s != EntityStatus.ACTIVE]

    def ready(self, now: float) -> str:
        """Whether the first plan may be made at ``now`` (after :meth:`update`).

        'all' (every entity active), 'deadline' (past it, with an agent and a target), ''.
        """
        if not self.missing('agent') and not self.missing('target'):
            return 'all'
        if now >= self.deadline and self.active('agent') and self.active('target'):
            return 'deadline'
        return ''

    def first_plan(self, now: float, commanded) -> str:
        """Whether the first plan may be made at ``now`` (after :meth:`update`).

        As :meth:`ready`, and before ``plan_deadline`` also every active agent in
        ``commanded`` (the agents whose controllers have sent a command): a world that
        starts at its first plan would otherwise run its agents uncommanded while a slow
        controllers process is still starting. 'all', 'deadline' or ''.
        """
        ready = self.ready(now)
        if ready and now < self.deadline and any(
                i not in commanded for i in self.active('agent')):
            return ''
        return ready


def positive_seconds_problem(name: str, value) -> str | None:
    """Why ``value`` is no good for parameter ``name`` (finite, > 0), or None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f'parameter {name} must be a number, got {value!r}'
    if not (math.isfinite(value) and value > 0):
        return f'parameter {name} must be finite and > 0, got {value}'
    return None


@dataclass
class LossRule:
    """The rule that loses an active agent whose command for a step is overdue.

    An active agent whose command for a step has not arrived ``command_timeout`` wall
    seconds after the step became commandable (``startup_timeout`` for step 0) is lost:
    it leaves the world, its target is freed, and the planner re-plans.

    ``command_timeout`` may change during a run (:meth:`set`).

    Waits are measured on :meth:`observe`'s clock, which leaves out the checker's own
    stalls (:class:`StallWatch`, gaps between looks longer than ``max_check_gap``): commands
    that arrived during one are still queued, untaken, and count against no agent. A node
    that looks every 50 ms sets it to a few looks; the default (inf) counts every gap.
    """

    command_timeout: float = 5.0
    startup_timeout: float = 120.0
    max_check_gap: float = math.inf
    stalls: StallWatch = field(init=False, repr=False)

    def __post_init__(self):
        for name in ('command_timeout', 'startup_timeout'):
            self.set(name, getattr(self, name))
        self.stalls = StallWatch(self.max_check_gap)

    @property
    def unobserved(self) -> float:
        """Seconds of the checker's stalls left out so far."""
        return self.stalls.unobserved

    def observe(self, now: float) -> float:
        """``now`` (s) less every stall of the checker so far (a look, :meth:`StallWatch.look`)."""
        self.stalls.look(now)
        return now - self.stalls.unobserved

    def scale_check_gap(self, factor: float) -> None:
        """Looks come on a clock ``factor`` times slower than the one observed (run time)."""
        self.max_check_gap *= factor
        self.stalls.max_gap = self.max_check_gap

    def set(self, name: str, value) -> None:
        """Set a timeout (s); ValueError naming it unless finite and > 0."""
        problem = positive_seconds_problem(name, value)
        if problem:
            raise ValueError(problem)
        setattr(self, name, float(value))

    def limit(self, step: int) -> float:
        return self.startup_timeout if step == 0 else self.command_timeout

    def lost(self, step: int, waited: float, active_agents, commanded) -> list:
        """The active agents to mark lost after ``waited`` wall s at ``step``."""
        if waited < self.limit(step):
            return []
        return [i for i in active_agents if i not in commanded]


def optimal_plan(pricing: Pricing, inputs: dict, time_s: float = 0.0,
                 backend: str = 'pot') -> Plan:
    """The optimal (``dyn``) plan over ``inputs`` (:meth:`World.plan_inputs`).

    ``inputs``: the active agents and targets, their models and states, the goals. Its
    ``predicted_cost`` is the predicted optimum Σ C[i, σ*(i)].
    """
    return make_plan(pricing, Policy.DYN, time_s, options=PlanOptions(backend=backend),
                     **inputs)


@dataclass(frozen=True)
class RunEvent:
    """One change of the active sets: a capture, a loss, a removal or an appearance."""

    kind: EventKind
    time: float
    agent: int | None = None
    target: int | None = None

    def __post_init__(self):
        object.__setattr__(self, 'kind', EventKind(self.kind))
        if self.agent is None and self.target is None:
            raise ValueError(f'event {str(self.kind)!r} names neither an agent nor a target')


def apply_scheduled_events(world, removed: list) -> list:
    """Apply the scheduled events of ``world`` due now, as :class:`RunEvent` s.

    The agents removed are appended to ``removed``.
    """
    events = []
    for event in world.apply_due_events():
        if event.type == 'agent_removed':
            removed.append(event.index)
            events.append(RunEvent(EventKind.REMOVED, world.time, agent=event.index))
        else:
            events.append(RunEvent(EventKind.APPEARED, world.time, target=event.index))
    return events


def separation_fields(separation) -> dict:
    """:class:`RunSummary` fields of a :class:`~.separation.Separation`."""
    return dict(safety_radius=separation.safety_radius,
                min_separation=separation.min_separation,
                separation_violations=separation.violations)


@dataclass
class RunSummary:
    """The result of one run, whoever ran it (reference simulator, graph, bag analysis).

    Times are s (sim time unless named wall); costs are the exact continuous costs.
    ``agent_costs`` (n,) sums to ``total_cost``; ``final_assignment`` maps active
    agents to their targets at the end. Wall-clock fields a run does not measure
    are NaN (the reference simulator has no lockstep).
    """

    scenario: str
    policy: str
    mode: str
    agents: int
    targets: int
    steps: int
    duration: float
    total_cost: float
    predicted_optimum: float
    remaining_cost: float
    switches: int
    plans: int
    captures: list = field(default_factory=list)         # of RunEvent (captured)
    lost_agents: list = field(default_factory=list)      # agent indices
    removed_agents: list = field(default_factory=list)   # agent indices
    final_assignment: dict = field(default_factory=dict)
    agent_costs: list = field(default_factory=list)
    assignment_time: float = 0.0
    wall_time: float = math.nan
    real_time_factor: float = math.nan
    stepping_wall_time: float = math.nan
    steps_per_second: float = math.nan
    dropped_messages: int = 0
    plan_ids: list = field(default_factory=list)         # the adopted plans, in order
    # Live runs (core.live_world) only: how the sim's published states lagged their sample
    # times and how old commands were when they took effect (run s); with timed commands
    # (command_timing stamp), how many came after their stamp + latency.
    timing: str = 'lockstep'
    late_commands: int = 0
    sim_lag_median: float = math.nan
    sim_lag_max: float = math.nan
    command_age_median: float = math.nan
    command_age_max: float = math.nan
    # Separation (core.separation) over the agents active at each world step: the closest
    # approach (m; inf with fewer than two agents, NaN in summaries from before it was
    # measured) and the approaches closer than safety_radius (m, 0: off). With the safety
    # filter (core.safety): the agent-steps whose command it changed, and those whose QP
    # was infeasible (flown with the least-violation command instead).
    safety_radius: float = 0.0
    min_separation: float = math.nan
    separation_violations: int = 0
    filtered_commands: int = 0
    infeasible_commands: int = 0

    @property
    def total_over_optimum(self) -> float:
        return (self.total_cost / self.predicted_optimum if self.predicted_optimum
                else math.nan)

    def as_dict(self) -> dict:
        """JSON-ready: numbers stay numbers, indices ints, keys of dicts strings."""
        data = asdict(self)
        data['captures'] = [{'time': c.time, 'agent': c.agent, 'target': c.target}
                            for c in self.captures]
        data['final_assignment'] = {str(a): int(j) for a, j in
                                    sorted(self.final_assignment.items())}
        data['agent_costs'] = [float(c) for c in self.agent_costs]
        data['total_over_optimum'] = self.total_over_optimum
        return data
