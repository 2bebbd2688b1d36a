# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The graph across hosts: network namespaces on one virtual switch, DDS over UDPv4.

Every host is a namespace the test makes (``virtual_hosts.VirtualHosts``, through
``GraphRun(hosts=…)``): its processes see only their own loopback and ``eth0``, and
Fast DDS is limited to UDPv4, so every message between hosts crosses the network
stack (the eth0 counters show it). Needs root; skipped, with the reason, without.
"""

import os
from pathlib import Path
import subprocess
import sys
import time

from dot_assign_ros.core.scenario import builtin_scenario
from dot_assign_ros.runner import GraphRun, RunStatus
from dot_assign_ros.virtual_hosts import unavailable, VirtualHosts
import pytest

from .test_graph import _check_against_reference

REASON = unavailable()
needs_hosts = pytest.mark.skipif(bool(REASON), reason=f'no virtual hosts here: {REASON}')

THREE_HOSTS = {'ground': ['sim', 'assignment'], 'robots_a': ['controllers_0'],
               'robots_b': ['controllers_1']}


def _netns_inode(pid) -> int:
    return os.stat(f'/proc/{pid}/ns/net').st_ino


def _namespaces() -> set:
    done = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True,
                          check=True)
    return {line.split()[0] for line in done.stdout.splitlines() if line.strip()}


@needs_hosts
def test_lockstep_run_across_three_hosts_equals_the_reference(domain_id):
    # Ground runs the sim and the assignment; two robot hosts run five controllers each.
    scenario = builtin_scenario('double_integrator', 10, seed=2, duration=1.0)
    run = GraphRun(scenario, 'dyn', domain_id=domain_id, controller_processes=2,
                   hosts=THREE_HOSTS)
    before = _namespaces()
    try:
        run.start()
        network = run.network
        made = {network.namespace(h) for h in THREE_HOSTS} | {network.switch}
        assert made <= _namespaces()
        for name, host in run.placement().items():
            inode = os.stat(f'/var/run/netns/{network.namespace(host)}').st_ino
            assert _netns_inode(run.processes[name].pid) == inode, (name, host)
            assert _netns_inode(run.processes[name].pid) != _netns_inode(os.getpid())
        finished = run.wait(timeout=240)
        counters = {h: network.link_counters(h) for h in THREE_HOSTS}
    finally:
        codes = run.stop()
    result = run.result(RunStatus.SUCCEEDED if finished else RunStatus.FAILED, codes)
    _check_against_reference(result, scenario, 'dyn')
    # The controllers' commands and the states reached them over eth0 (UDP), both ways.
    for host in ('robots_a', 'robots_b'):
        assert counters[host]['tx_bytes'] > 20_000 and counters[host]['rx_bytes'] > 20_000, \
            counters
    # Nothing is left: the run's namespaces are gone, and so are its processes.
    assert _namespaces() == before
    assert all(p.poll() is not None for p in run.processes.values())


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
                          cwd=Path(__file__).resolve().parents[1])
    assert done.returncode == 2, done.stderr
    assert "--hosts 'ground': expected HOST:PROCESS" in done.stderr


@needs_hosts
def test_a_short_link_outage_pauses_lockstep_and_the_result_is_unchanged(domain_id):
    # robots_b's cable is pulled for 2 s mid-run, less than command_timeout: the sim waits
    # for its commands, DDS retransmits once the link is back, and the run ends as if
    # nothing had happened.
    scenario = builtin_scenario('double_integrator', 4, seed=5, duration=4.0)
    run = GraphRun(scenario, 'dyn', domain_id=domain_id, controller_processes=2,
                   command_timeout=15.0, hosts=THREE_HOSTS)
    try:
        run.start()
        deadline = time.monotonic() + 180
        while not run._listener.plans:
            assert time.monotonic() < deadline, 'no plan within 180 s'
            assert not run._listener.summary_event.wait(0.05), 'the run ended before the fault'
        run.network.set_link('robots_b', up=False)
        outage = time.monotonic()
        ended_during = run._listener.summary_event.wait(2.0)
        run.network.set_link('robots_b', up=True)
        outage = time.monotonic() - outage
        finished = run.wait(timeout=240)
    finally:
        codes = run.stop()
    assert not ended_during, 'the run went on without robots_b: pick a longer run'
    assert outage >= 2.0
    result = run.result(RunStatus.SUCCEEDED if finished else RunStatus.FAILED, codes)
    _check_against_reference(result, scenario, 'dyn')
    assert result.lost_agents == []


@needs_hosts
def test_a_long_link_outage_loses_that_hosts_agents_and_replans_the_rest(domain_id):
    # robots_b is unplugged for longer than command_timeout: its agents (1 and 3) are lost,
    # the others are re-planned once, and the run completes without them.
    scenario = builtin_scenario('double_integrator', 4, seed=5, duration=6.0)
    run = GraphRun(scenario, 'dyn', domain_id=domain_id, controller_processes=2,
                   command_timeout=4.0, hosts=THREE_HOSTS)
    try:
        run.start()
        deadline = time.monotonic() + 180
        while not run._listener.plans:
            assert time.monotonic() < deadline, 'no plan within 180 s'
            assert not run._listener.summary_event.wait(0.05), 'the run ended before the fault'
        run.network.set_link('robots_b', up=False)
        ended_during = run._listener.summary_event.wait(10.0)
        run.network.set_link('robots_b', up=True)
        finished = run.wait(timeout=240)
    finally:
        codes = run.stop()
    result = run.result(RunStatus.SUCCEEDED if finished else RunStatus.FAILED, codes)
    assert result.status == RunStatus.SUCCEEDED, result.message
    assert set(codes.values()) == {0}, codes
    assert not ended_during, 'the run ended during the outage: pick a longer run'
    assert sorted(result.lost_agents) == [1, 3]
    assert result.summary.plans == 2                 # the first plan, and one re-plan
    assert set(result.final_assignment) == {0, 2}


@needs_hosts
def test_a_run_discovering_through_a_discovery_server_equals_the_reference(domain_id):
    scenario = builtin_scenario('double_integrator', 4, seed=3, duration=0.5)
    run = GraphRun(scenario, 'dyn', domain_id=domain_id, controller_processes=2,
                   hosts=THREE_HOSTS, discovery_server=True)
    result = run.run(timeout=240)
    _check_against_reference(result, scenario, 'dyn')
    assert 'discovery' in result.exit_codes
    assert run.supervisor.env['ROS_DISCOVERY_SERVER'] == '10.231.0.1:11811'
