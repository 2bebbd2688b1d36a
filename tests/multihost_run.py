# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""One run across virtual hosts, in a fresh process, as ``tests/test_multihost.py`` needs it.

    python -m tests.multihost_run CASE DOMAIN_ID

Fast DDS keeps process-wide state from a process's first participant, so the runner's
listener (made inside the sim's host) must be the first DDS participant of its process:
the pytest process has made many. CASE is ``three_hosts``, ``short_outage`` or
``discovery_server``; prints the run's result as one JSON line.
"""

import json
import os
import sys
import time

from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.runner import GraphRun, RunStatus

THREE_HOSTS = {'ground': ['sim', 'assignment'], 'robots_a': ['controllers_0'],
               'robots_b': ['controllers_1']}

CASES = {
    'three_hosts': (dict(n=10, seed=2, duration=1.0), dict(), None),
    'short_outage': (dict(n=4, seed=5, duration=4.0), dict(command_timeout=15.0, real_time=True),
                     2.0),
    'discovery_server': (dict(n=4, seed=3, duration=0.5), dict(discovery_server=True), None),
}


def scenario_of(case: str):
    spec = CASES[case][0]
    return builtin_scenario('double_integrator', spec['n'], seed=spec['seed'],
                            duration=spec['duration'])


def main(case: str, domain_id: int) -> dict:
    _, options, outage = CASES[case]
    run = GraphRun(scenario_of(case), 'dyn', domain_id=domain_id, controller_processes=2,
                   hosts=THREE_HOSTS, **options)
    out = {'outage_s': None, 'ended_during_outage': False, 'ended_before_outage': False}
    finished = False
    try:
        run.start()
        network = run.network
        out['placed_in_host'] = {
            name: os.stat(f'/proc/{run.processes[name].pid}/ns/net').st_ino == os.stat(
                f'/var/run/netns/{network.namespace(host)}').st_ino
            for name, host in run.placement().items()}
        out['namespaces'] = sorted([network.namespace(h) for h in THREE_HOSTS]
                                   + [network.switch])
        if outage is not None:
            deadline = time.monotonic() + 180
            while not run._listener.plans and time.monotonic() < deadline:
                if run._listener.summary_event.wait(0.05):
                    break
            # Cut mid-run, not at step 0 (whose commands have the longer startup_timeout):
            # paced at real time, 1 s after the plan is some 50 steps in.
            out['ended_before_outage'] = run._listener.summary_event.wait(1.0)
            network.set_link('robots_b', up=False)
            began = time.monotonic()
            out['ended_during_outage'] = run._listener.summary_event.wait(outage)
            network.set_link('robots_b', up=True)
            out['outage_s'] = time.monotonic() - began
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
               discovery_server=run.supervisor.env.get('ROS_DISCOVERY_SERVER'),
               all_exited=all(p.poll() is not None for p in run.processes.values()))
    return out


if __name__ == '__main__':
    print(json.dumps(main(sys.argv[1], int(sys.argv[2]))), flush=True)
