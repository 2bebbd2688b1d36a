# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""ros.diagnostics: the separation status sim_node puts on /diagnostics (issue 22)."""

from __future__ import annotations

from dot_assign_ros.core.separation import SeparationMonitor
from dot_assign_ros.ros.diagnostics import diagnostics_msg, SeparationReport
import numpy as np

NAMES = ['agent_0', 'agent_1', 'agent_2']


def _values(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def _observe(monitor, gaps, t):
    """Agents 0, 1, 2 on a line: agent 1 ``gaps[0]`` m past 0, agent 2 ``gaps[1]`` past 1."""
    x1 = gaps[0]
    monitor.observe([0, 1, 2], np.array([[0.0, 0, 0], [x1, 0, 0], [x1 + gaps[1], 0, 0]]), t)


def test_a_pair_inside_the_radius_warns_naming_it_and_its_distance():
    from diagnostic_msgs.msg import DiagnosticStatus
    monitor = SeparationMonitor(0.3)
    report = SeparationReport('/sim', monitor, NAMES)
    _observe(monitor, (1.0, 1.0), 0.0)
    assert report.changes() is None                 # nothing inside yet: nothing new to say
    ok = report.status()
    assert ok.level == DiagnosticStatus.OK and ok.name == '/sim: separation'
    assert _values(ok)['min_separation'] == '1.0'
    _observe(monitor, (0.2, 0.1), 0.1)              # both pairs inside; 1–2 the closest
    warn = report.changes()
    assert warn.level == DiagnosticStatus.WARN
    assert warn.message.startswith('agent_1 and agent_2 0.100 m apart')
    values = _values(warn)
    assert values['closest_pair'] == 'agent_1 agent_2'
    assert float(values['closest_distance']) == float(monitor.min_separation)
    assert float(values['closest_time']) == 0.1
    assert values['pairs'] == 'agent_1/agent_2 0.100, agent_0/agent_1 0.200'
    assert (values['separation_violations'], values['pairs_inside']) == ('2', '2')
    assert values['safety_radius'] == '0.3' and values['closest_agents'] == 'agent_1 agent_2'
    assert report.status().level == DiagnosticStatus.WARN
    _observe(monitor, (0.2, 0.1), 0.2)
    assert report.changes() is None                 # the same pairs still inside: said once
    # Agent 2 passes inside and out between two looks: still reported, then the all-clear.
    _observe(monitor, (0.5, 0.5), 0.3)
    assert report.changes().level == DiagnosticStatus.OK
    _observe(monitor, (0.5, 0.05), 0.4)
    _observe(monitor, (0.5, 0.5), 0.5)
    again = report.changes()
    assert again.level == DiagnosticStatus.WARN and _values(again)['pairs_inside'] == '0'
    assert _values(again)['closest_pair'] == 'agent_1 agent_2'
    assert _values(again)['separation_violations'] == '3'
    cleared = report.changes()
    assert cleared.level == DiagnosticStatus.OK and 'none inside' in cleared.message


def test_without_a_radius_the_status_reports_the_closest_approach_only():
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticStatus
    monitor = SeparationMonitor(0.0)
    report = SeparationReport('/sim', monitor, NAMES)
    _observe(monitor, (0.05, 1.0), 0.0)
    assert report.changes() is None
    msg = diagnostics_msg(Time(sec=2), [('/sim', 'step 1', {'step': 1}), report.status()])
    assert [s.name for s in msg.status] == ['/sim', '/sim: separation']
    status = msg.status[1]
    assert status.level == DiagnosticStatus.OK
    assert status.message == 'closest approach so far 0.050 m'
    assert _values(status)['closest_agents'] == 'agent_0 agent_1'
    assert 'dropped_total' not in _values(status)


def test_drops_are_all_counted_and_logged_first_of_each_reason_then_once_a_second():
    from dot_assign_ros.ros.diagnostics import DropCounter

    class Logger:
        def __init__(self):
            self.lines = []

        def warning(self, text, **kwargs):
            assert not kwargs               # throttled here, not by rclpy (its frame walk)
            self.lines.append(text)
    now = [100.0]
    logger = Logger()
    drops = DropCounter(logger, clock=lambda: now[0])
    for k in range(1000):                   # a thousand stale drops in 0.5 s
        now[0] = 100.0 + k * 0.0005
        drops.drop('stale', f'#{k}')
    drops.drop('bad_state', 'x is nan')     # a new reason: logged at once
    now[0] = 101.2
    drops.drop('stale', 'late')
    assert drops.counts == {'stale': 1001, 'bad_state': 1}
    assert drops.total == 1002 and drops.as_values()['dropped_stale'] == 1001
    assert logger.lines == ['dropped message (stale, #1): #0', 'dropped message (stale, #2): #1',
                            'dropped message (bad_state, #1): x is nan',
                            'dropped message (stale, #1001): late']
