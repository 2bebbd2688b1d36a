# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The graph across hosts: network namespaces on one virtual switch, DDS over UDPv4.

Every host is a namespace the run makes (``virtual_hosts.VirtualHosts``, through
``GraphRun(hosts=…)``, in a fresh process: ``tests/multihost_run.py``): its processes
see only their own loopback and ``eth0``, and
Fast DDS is limited to UDPv4, so every message between hosts crosses the network
stack (the eth0 counters show it). Needs root; skipped, with the reason, without.
"""

import json
import math
import os
from pathlib import Path
import subprocess
import sys

from dot_assign_ros import bag_io
from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.core.simulator import simulate
from dot_assign_ros.ros.virtual_hosts import unavailable, VirtualHosts
from dot_assign_ros.tools import analysis
from dot_assign_ros.tools.runner import GraphRun
import numpy as np
import pytest

from ..multihost_run import scenario_of
from ..rosutil import close, diagnostic_counter

ROOT = Path(__file__).resolve().parents[2]

REASON = unavailable()
#: Set by .ci/run: where virtual hosts are expected, their absence fails these tests.
REQUIRE = 'DOT_ASSIGN_REQUIRE_VIRTUAL_HOSTS'


@pytest.fixture
def virtual_hosts_available():
    """Skip (or, with ``DOT_ASSIGN_REQUIRE_VIRTUAL_HOSTS=1``, fail) without virtual hosts."""
    if REASON:
        if os.environ.get(REQUIRE) == '1':
            pytest.fail(f'{REQUIRE}=1 but no virtual hosts here: {REASON}')
        pytest.skip(f'no virtual hosts here: {REASON}')


needs_hosts = pytest.mark.usefixtures('virtual_hosts_available')


def _namespaces() -> set:
    done = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True,
                          check=True)
    return {line.split()[0] for line in done.stdout.splitlines() if line.strip()}


def _run_in_a_fresh_process(case: str, domain_id: int) -> dict:
    """``tests/multihost_run.py CASE`` in its own process (see there why), its result."""
    done = subprocess.run([sys.executable, '-m', 'tests.multihost_run', case, str(domain_id)],
                          capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _check_equals_reference(out: dict, case: str):
    scenario = scenario_of(case)
    reference = simulate(scenario, 'dyn', 'digital')
    assert out['status'] == 'succeeded', out['message']
    assert set(out['exit_codes'].values()) == {0}, out['exit_codes']
    assert {int(k): v for k, v in out['final_assignment'].items()} == \
        reference.final_assignment
    # The graph flies the reference's arithmetic: equal to 1e-12, as on one host.
    assert close(out['total_cost'], reference.total_cost, 1e-12), \
        (out['total_cost'], reference.total_cost)
    np.testing.assert_allclose(out['agent_costs'], reference.cumulative_cost[-1], rtol=1e-12)
    assert out['switches'] == reference.switches
    assert close(out['predicted_optimum'], reference.predicted_optimum, 1e-12)
    assert out['steps'] == scenario.num_steps and out['plans'] == len(reference.plans)
    assert out['lost_agents'] == []


@needs_hosts
def test_lockstep_run_across_three_hosts_equals_the_reference(domain_id):
    # Ground runs the sim and the assignment; two robot hosts run five controllers each.
    before = _namespaces()
    out = _run_in_a_fresh_process('three_hosts', domain_id)
    _check_equals_reference(out, 'three_hosts')
    # Every process ran inside its host's namespace, not this one.
    assert out['placed_in_host'] and all(out['placed_in_host'].values()), out['placed_in_host']
    # The controllers' commands and the states reached them over eth0 (UDP), both ways.
    counters = out['counters']
    for host in ('robots_a', 'robots_b'):
        assert counters[host]['tx_bytes'] > 20_000 and counters[host]['rx_bytes'] > 20_000, \
            counters
    # Nothing is left: the run's namespaces are gone, and so are its processes.
    assert out['all_exited']
    assert not set(out['namespaces']) & _namespaces() and _namespaces() == before


@needs_hosts
def test_virtual_hosts_talk_only_over_their_switch():
    code = ('import socket,sys; s=socket.socket(socket.AF_INET, socket.SOCK_DGRAM); '
            's.settimeout(20); s.bind(("0.0.0.0", 47123)); print(s.recvfrom(100)[0].decode())')
    with VirtualHosts(['a', 'b'], prefix=f'dart{os.getpid()}') as hosts:
        receiver = subprocess.Popen(hosts.command('b', [sys.executable, '-c', code]),
                                    stdout=subprocess.PIPE, text=True)
        address = hosts.addresses['b'].split('/')[0]
        send = ('import socket,time\nfor _ in range(100):\n'
                f'    socket.socket(socket.AF_INET, socket.SOCK_DGRAM).sendto(b"hi", '
                f'("{address}", 47123)); time.sleep(0.05)')
        sender = subprocess.Popen(hosts.command('a', [sys.executable, '-c', send]))
        out, _ = receiver.communicate(timeout=30)
        sender.kill()
        sender.wait()
        assert out.strip() == 'hi'
        # The host namespaces do not have this machine's interfaces: only lo and eth0.
        links = subprocess.run(['ip', '-n', hosts.namespace('a'), '-o', 'link'],
                               capture_output=True, text=True, check=True).stdout
        assert sorted(line.split(':')[1].strip().split('@')[0]
                      for line in links.splitlines()) == ['eth0', 'lo']
        made = {hosts.namespace('a'), hosts.namespace('b'), hosts.switch}
        assert made <= _namespaces()
    assert not made & _namespaces()


def test_a_placement_naming_no_process_is_refused_before_any_host_is_made():
    scenario = builtin_scenario('double_integrator', 2, seed=1, duration=0.2)
    with pytest.raises(ValueError, match="names 'planner', which is no process"):
        GraphRun(scenario, hosts={'ground': ['sim', 'planner']})
    with pytest.raises(ValueError, match='placed on both'):
        GraphRun(scenario, hosts={'a': ['sim', 'controllers'], 'b': ['controllers_0']})


def test_cli_hosts_syntax_errors_exit_2():
    done = subprocess.run([sys.executable, '-m', 'dot_assign_ros.cli', 'run', '--agents', '2',
                           '--hosts', 'ground'], capture_output=True, text=True, timeout=120,
                          cwd=ROOT)
    assert done.returncode == 2, done.stderr
    assert "--hosts 'ground': expected HOST:PROCESS" in done.stderr


@needs_hosts
def test_a_short_link_outage_pauses_lockstep_and_the_result_is_unchanged(domain_id):
    # robots_b's cable is pulled for 2 s mid-run, less than command_timeout: the sim waits
    # for its commands, DDS retransmits once the link is back, and the run ends as if
    # nothing had happened.
    out = _run_in_a_fresh_process('short_outage', domain_id)
    assert not out['ended_before_outage'] and not out['ended_during_outage'], out
    # The outage paused the run: 4 s of sim time at real time took the outage longer.
    assert out['sim_wall_time'] >= 4.0 + 2.0 - 0.5, out['sim_wall_time']
    assert out['outage_s'] >= 2.0
    _check_equals_reference(out, 'short_outage')


@needs_hosts
def test_a_run_discovering_through_a_discovery_server_equals_the_reference(domain_id):
    out = _run_in_a_fresh_process('discovery_server', domain_id)
    _check_equals_reference(out, 'discovery_server')
    assert 'discovery' in out['exit_codes']
    assert out['discovery_server'] == '10.231.0.1:11811'


def _check_lost_host_replanned(out: dict, case: str):
    """robots_b (controllers_1: agents 1 and 3) lost, the rest re-planned, all exited 0."""
    scenario = scenario_of(case)
    assert not out['ended_before_outage'] and not out['ended_during_outage'], out
    assert out['outage_s'] >= 2.0
    assert out['status'] == 'succeeded', out['message']
    assert set(out['exit_codes'].values()) == {0}, out['exit_codes']
    assert out['all_exited']
    robots_b = list(range(1, scenario.num_agents, 2))
    assert sorted(out['lost_agents']) == robots_b, out['lost_agents']
    lost_events = sorted(agent for kind, agent in out['events'] if kind == 'lost')
    assert lost_events == robots_b, out['events']
    # The first plan and at least one re-plan at the loss, over the agents left.
    assert out['plans'] >= 2, out['plans']
    assert set(map(int, out['final_assignment'])) == set(range(0, scenario.num_agents, 2))
    assert math.isfinite(out['total_cost']) and out['total_cost'] > 0, out['total_cost']
    assert all(math.isfinite(c) for c in out['agent_costs'])


@needs_hosts
def test_a_long_link_outage_loses_that_hosts_agents_and_replans_the_rest(domain_id):
    # robots_b's cable is pulled mid-run (sim time ≥ 0.5 s, paced at real time) for 3 s,
    # longer than command_timeout (1.5 s): the sim loses its agents, the assignment
    # re-plans the rest, the run completes, every process exits 0, the bag is whole.
    out = _run_in_a_fresh_process('long_outage', domain_id)
    assert out['cut_at_sim_time'] >= 0.5
    _check_lost_host_replanned(out, 'long_outage')
    assert out['steps'] == scenario_of('long_outage').num_steps
    found = analysis.analyze_bag(out['bag'])
    assert found.complete and not found.recovered_from
    assert found.steps_analyzed == out['steps']
    # The bag, re-priced offline, says what the sim summed live.
    assert close(found.total_cost, out['total_cost'], 1e-6), (found.total_cost,
                                                              out['total_cost'])
    assert found.plans == out['plans']


@needs_hosts
def test_a_link_outage_in_live_mode_gives_safe_commands_then_loses_and_replans(domain_id):
    # Live timing, robots_b unplugged 2 s, 0.5 s after the world started: its controllers'
    # states go stale (> state_timeout, 0.5 s) and they command the safe input; the sim,
    # not hearing them for command_timeout (1 s), loses their agents and stops publishing
    # their states, and the assignment re-plans the rest (agent_timeout). With the link
    # back the lost stay lost (the sim's loss is final; no state of theirs comes back).
    out = _run_in_a_fresh_process('live_outage', domain_id)
    _check_lost_host_replanned(out, 'live_outage')
    assert bag_io.bag_is_complete(out['bag'])
    recorded = _bag_messages(out['bag'], {'/diagnostics', '/sim/summary'})
    assert recorded['/sim/summary'], 'no summary in the bag'
    n = scenario_of('live_outage').num_agents
    robots_b = [f'/agent_{i}/controller' for i in range(1, n, 2)]
    robots_a = [f'/agent_{i}/controller' for i in range(0, n, 2)]

    def stale_by(wall: float) -> dict:
        """Each controller's safe commands for a stale own state, as reported by ``wall``."""
        # Live, /diagnostics is stamped on the wall clock (and so is the bag).
        messages = {'/diagnostics': [m for t, m in recorded['/diagnostics'] if t <= wall * 1e9]}
        return {node: diagnostic_counter(messages, node, 'safe_stale_state')
                for node in robots_a + robots_b}
    before, after = stale_by(out['cut_wall']), stale_by(out['restored_wall'])
    during = {node: after[node] - before[node] for node in after}
    # Cut off, robots_b's controllers commanded the safe input (their reports stamped during
    # the outage reached the bag once the link was back); robots_a's, connected, less (a
    # loaded machine can delay the sim's states past state_timeout for all of them).
    assert min(during[node] for node in robots_b) >= 10, (before, after)
    assert max(during[node] for node in robots_a) < min(during[node] for node in robots_b), \
        (before, after)


def _bag_messages(bag, wanted: set) -> dict:
    """``(bag time ns, message)`` of the ``wanted`` topics in ``bag``, in time order, by topic."""
    from rosbags.highlevel import AnyReader
    found = {topic: [] for topic in wanted}
    with AnyReader([Path(bag)]) as reader:
        connections = [c for c in reader.connections if c.topic in wanted]
        for connection, stamp, raw in reader.messages(connections=connections):
            found[connection.topic].append((stamp, reader.deserialize(raw, connection.msgtype)))
    return found
