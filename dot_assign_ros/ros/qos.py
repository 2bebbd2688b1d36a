# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The graph's QoS profiles, chosen once and used by every node.

* ``STATE``: odometry and exact states. RELIABLE + TRANSIENT_LOCAL, depth 1:
  the graph runs in lockstep, so exactly one state per entity is in flight,
  none may be lost, and a node that joins late (a restarted controller) must
  see the current state or the step never completes.
* ``STATE_IN``: what the nodes subscribe to STATE topics with: the same, but a
  reader queue of 4. Depth does not take part in QoS matching; a late joiner
  still gets only the writer's current sample, but a stray sample from another
  publisher (a bad or stale state) can no longer displace the sim's state from
  a depth-1 queue before the callback has taken it (the step would then wait for
  ``command_timeout`` and lose the agent).
* ``STATE_LIVE``: what the nodes subscribe to states with in ``live`` timing: BEST_EFFORT
  + VOLATILE, depth 1. A live node uses only each entity's newest state, so a node that
  falls behind (a controllers process hearing 200 entities at 20 Hz on 2 cores) must
  not work through a queue of superseded ones: with depth 10 it took each state up to
  half a second late, and its agents flew on safe commands. With depth 1 DDS keeps the
  newest sample only, and a sample superseded before the node took it is never read
  (nor counted, if it was bad). QoS matching takes the reader's policy as a minimum the writer must
  offer: a best-effort reader matches reliable and best-effort writers, a volatile reader
  volatile and transient-local ones. So every usual odometry publisher is heard: the
  default (reliable, volatile), sensor data (best effort, PX4's bridge), our sim's
  latched states. A RELIABLE reader would miss sensor-data publishers, a TRANSIENT_LOCAL
  one every default publisher (Fast DDS: ``requesting incompatible QoS``). Nothing is
  lost by it: a live node uses the newest state, and the next one is on its way.
* ``LATCHED``: facts that hold until replaced (goals, plans, per-agent
  targets, the sim's status and summary). RELIABLE + TRANSIENT_LOCAL, depth 1.
* ``PLANS``: ``/plan``, RELIABLE + TRANSIENT_LOCAL, depth 100: under ``emd`` a
  plan comes every re-plan period, and a recorder or the runner must get every one,
  not just the newest.
* ``EVENTS``: captures and losses, RELIABLE + TRANSIENT_LOCAL, depth 100, so a
  late subscriber (a recorder) still gets the history.
* ``COMMAND``: commands, RELIABLE, VOLATILE, depth 10: a stale command must
  never reach a newly started simulator.
* ``COMMAND_IN``: what the sim subscribes to commands with: the same, but KEEP_ALL. A
  reader's KEEP_LAST queue is shared by every publisher of a topic, so a second
  publisher that sends faster than the sim takes (a flood on ``/agent_1/cmd``) pushed
  the agent's own controller's command out before the gate (``PublisherGate``) could
  drop the stranger's, and the agent was lost for want of a command. A KEEP_ALL reader
  keeps every sample until it is taken; when its resource limits fill, a reliable
  writer's samples wait (and are repaired) rather than being lost. History takes no part
  in QoS matching; the publishers keep KEEP_LAST, so a slow or dead sim never blocks one.
* ``CLOCK``: ``/clock``, RELIABLE, depth 10 (rclpy's time source accepts it).
* ``DIAGNOSTICS``: ``/diagnostics``, RELIABLE, VOLATILE, depth 10 (rclpy's default).
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = ['STATE', 'STATE_IN', 'STATE_LIVE', 'LATCHED', 'PLANS', 'EVENTS', 'COMMAND',
           'COMMAND_IN', 'CLOCK',
           'DIAGNOSTICS']

STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATE_IN = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=4,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
STATE_LIVE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                        reliability=ReliabilityPolicy.BEST_EFFORT,
                        durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
PLANS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL)
EVENTS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL)
COMMAND = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
COMMAND_IN = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                   reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.VOLATILE)
DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
