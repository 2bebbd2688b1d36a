# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The report on sim/ready that the runner's listener and the tests' observer share.

``BackgroundNode.report_ready``: a sim waiting for a name steps once that name is heard,
which must not happen before the node's every subscription has a publisher, and happens
once. Here a plain observer stands where the sim is.
"""

from diagnostic_msgs.msg import DiagnosticArray
from dot_assign_ros.ros import qos, topics
from dot_assign_ros.ros._listener import READY_NAME, RunListener
from std_msgs.msg import String

from ..rosutil import Observer

READY = f'/{topics.READY.name}'


def _reports(sim) -> list:
    return [msg.data for msg in sim.messages[READY]]


def test_ready_is_reported_once_after_every_subscription_has_a_publisher(domain_id):
    waiting = Observer(domain_id, 'waiting')
    sim = Observer(domain_id, 'stand_in_sim')
    try:
        waiting.subscribe(String, '/probe_a', qos.EVENTS)
        waiting.subscribe(String, '/probe_b', qos.EVENTS)
        waiting.report_ready('waiting')
        sim.subscribe(String, READY, topics.READY.profile)
        sim.publisher(String, '/probe_a', qos.EVENTS)
        # /probe_b has no publisher yet: whatever discovery has done by the deadline,
        # nothing may be reported.
        assert not sim.wait_for(lambda m: m[READY], 5.0), _reports(sim)
        sim.publisher(String, '/probe_b', qos.EVENTS)
        assert sim.wait_for(lambda m: m[READY], 60.0)
        assert not sim.wait_for(lambda m: len(m[READY]) > 1, 2.0), _reports(sim)
        assert _reports(sim) == ['waiting']
    finally:
        waiting.close()
        sim.close()


def test_the_runner_listener_reports_once_the_sim_publishes_what_it_hears(domain_id):
    listener = RunListener(domain_id)
    sim = Observer(domain_id, 'stand_in_sim')
    try:
        sim.subscribe(String, READY, topics.READY.profile)
        for topic in (topics.SUMMARY, topics.PLAN, topics.EVENTS):
            sim.publisher(DiagnosticArray, f'/{topic.name}', topic.profile)
        assert sim.wait_for(lambda m: m[READY], 60.0)
        assert not sim.wait_for(lambda m: len(m[READY]) > 1, 2.0), _reports(sim)
        assert _reports(sim) == [READY_NAME]
    finally:
        listener.close()
        sim.close()
