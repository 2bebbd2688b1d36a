# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""One run across virtual hosts, in a fresh process, as ``tests/graph/test_multihost.py`` needs it.

    python -m tests.multihost_run CASE DOMAIN_ID

Fast DDS keeps process-wide state from a process's first participant, so the runner's
listener (made inside the sim's host) must be the first DDS participant of its process:
the pytest process has made many. CASE is one of :data:`CASES`; prints the run's result
as one JSON line.

A case with an outage pulls robots_b's cable only once the run is provably under way:
lockstep, once ``/clock`` (heard from inside the ground host) has passed ``cut_at`` s of
sim time, so the first plan and many steps are done; live, ``cut_at`` wall seconds after
the first plan was heard (the live world starts at the plan and runs on the wall clock).
"""

from dataclasses import dataclass, field
import json
import math
import os
from pathlib import Path
import sys
import tempfile
import time

from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.ros import topics
from dot_assign_ros.tools.runner import GraphRun, RunStatus

THREE_HOSTS = {'ground': ['sim', 'assignment'], 'robots_a': ['controllers_0'],
               'robots_b': ['controllers_1']}


@dataclass(frozen=True)
class Case:
    """A run across THREE_HOSTS: its scenario, GraphRun options and robots_b's outage."""

    scenario: dict
    options: dict = field(default_factory=dict)
    outage: float | None = None       # s robots_b's link is down
    cut_at: float = 1.0               # s into the run (see the module docstring)
    bag: bool = False


CASES = {
    'three_hosts': Case(dict(n=10, seed=2, duration=1.0)),
    # Shorter than command_timeout: lockstep waits and resumes.
    'short_outage': Case(dict(n=4, seed=5, duration=4.0),
                         dict(command_timeout=15.0, real_time=True), outage=2.0),
    # Longer than command_timeout: robots_b's agents are lost, the rest re-planned.
    'long_outage': Case(dict(n=4, seed=5, duration=4.0),
                        dict(command_timeout=1.5, real_time=True), outage=3.0, cut_at=0.5,
                        bag=True),
    # Live: robots_b's controllers go stale (safe commands); the sim, silent for
    # command_timeout, loses robots_b's agents and the assignment re-plans the rest.
    'live_outage': Case(dict(n=4, seed=5, duration=5.0),
                        dict(timing='live', command_timeout=1.0), outage=2.0, cut_at=0.5,
                        bag=True),
    'discovery_server': Case(dict(n=4, seed=3, duration=0.5), dict(discovery_server=True)),
}


def scenario_of(case: str):
    spec = CASES[case].scenario
    return builtin_scenario('double_integrator', spec['n'], seed=spec['seed'],
                            duration=spec['duration'])


def _sim_time_heard(listener):
    """A callable: the newest ``/clock`` the listener's node heard (s), -inf before any."""
    from rosgraph_msgs.msg import Clock
    from dot_assign_ros.ros import qos
    newest = [-math.inf]

    def on_clock(msg):
        newest[0] = max(newest[0], msg.clock.sec + 1e-9 * msg.clock.nanosec)
    listener.node.create_subscription(Clock, topics.CLOCK.name, on_clock, qos.CLOCK)
    return lambda: newest[0]


def _wait_until_under_way(run, case: Case, sim_time) -> bool:
    """Block until the run is ``case.cut_at`` s in (module docstring); False if it ended."""
    listener = run._listener
    deadline = time.monotonic() + 180
    if case.options.get('timing') == 'live':
        while not listener.plans:
            if listener.summary_event.wait(0.02) or time.monotonic() > deadline:
                return False
        return not listener.summary_event.wait(case.cut_at)
    while sim_time() < case.cut_at:
        if listener.summary_event.wait(0.02) or time.monotonic() > deadline:
            return False
    return True


def main(case_name: str, domain_id: int) -> dict:
    case = CASES[case_name]
    log_dir = Path(tempfile.mkdtemp(prefix='dot-assign-hosts-'))
    run = GraphRun(scenario_of(case_name), 'dyn', domain_id=domain_id, controller_processes=2,
                   hosts=THREE_HOSTS, log_dir=log_dir,
                   bag=log_dir / 'bag' if case.bag else None, **case.options)
    out = {'outage_s': None, 'ended_during_outage': False, 'ended_before_outage': False,
           'bag': str(run.bag) if run.bag else None}
    finished = False
    try:
        run.start()
        network = run.network
        sim_time = _sim_time_heard(run._listener)
        out['placed_in_host'] = {
            name: os.stat(f'/proc/{run.processes[name].pid}/ns/net').st_ino == os.stat(
                f'/var/run/netns/{network.namespace(host)}').st_ino
            for name, host in run.placement().items()}
        out['namespaces'] = sorted([network.namespace(h) for h in THREE_HOSTS]
                                   + [network.switch])
        if case.outage is not None:
            out['ended_before_outage'] = not _wait_until_under_way(run, case, sim_time)
            out['cut_at_sim_time'] = sim_time()
            network.set_link('robots_b', up=False)
            began, out['cut_wall'] = time.monotonic(), time.time()
            out['ended_during_outage'] = run._listener.summary_event.wait(case.outage)
            network.set_link('robots_b', up=True)
            out['outage_s'], out['restored_wall'] = time.monotonic() - began, time.time()
        finished = run.wait(timeout=240)
        out['counters'] = {h: network.link_counters(h) for h in THREE_HOSTS}
    finally:
        codes = run.stop()
    result = run.result(RunStatus.SUCCEEDED if finished else RunStatus.FAILED, codes)
    s = result.summary
    out.update(status=str(result.status), message=result.message, exit_codes=codes,
               total_cost=result.total_cost, predicted_optimum=result.predicted_optimum,
               agent_costs=result.agent_costs, switches=result.switches,
               final_assignment={str(k): v for k, v in result.final_assignment.items()},
               lost_agents=result.lost_agents, captures=len(result.captures),
               plans=s.plans if s else None, steps=s.steps if s else None,
               sim_wall_time=s.wall_time if s else None,
               events=[(str(e.kind), e.agent) for e in result.events],
               discovery_server=run.supervisor.env.get('ROS_DISCOVERY_SERVER'),
               all_exited=all(p.poll() is not None for p in run.processes.values()))
    return out


if __name__ == '__main__':
    print(json.dumps(main(sys.argv[1], int(sys.argv[2]))), flush=True)
