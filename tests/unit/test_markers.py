# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""markers_node's message: the markers and ids of a world, and the deletions of the silent."""

from __future__ import annotations

from dot_assign_ros.nodes.markers_node import markers_msg
import numpy as np
import pytest


def test_markers_msg_ids_and_deletions():
    from builtin_interfaces.msg import Time
    from visualization_msgs.msg import Marker
    agents = {0: ('agent_0', np.array([1.0, 2.0, 3.0])), 2: ('agent_2', np.zeros(3))}
    targets = {1: ('target_1', np.array([4.0, 5.0, 6.0]))}
    msg = markers_msg('map', Time(sec=3), agents, targets, {0: 1, 2: 0}, num_agents=3,
                      gone=[('target', 0)])
    by_ns = {}
    for marker in msg.markers:
        by_ns.setdefault(marker.ns, []).append(marker)
        assert marker.header.frame_id == 'map' and marker.header.stamp.sec == 3
    assert [(m.id, m.type) for m in by_ns['agents']] == [(0, Marker.SPHERE), (2, Marker.SPHERE)]
    adds = [m for m in by_ns['targets'] if m.action == Marker.ADD]
    deletes = [(m.ns, m.id) for m in msg.markers if m.action == Marker.DELETE]
    assert [(m.id, m.type) for m in adds] == [(1, Marker.CUBE)]
    assert sorted(deletes) == [('labels', 3), ('targets', 0)]
    assert {m.text for m in by_ns['labels']} >= {'agent_0', 'agent_2', 'target_1'}
    (lines,) = by_ns['assignment']
    # Only agent_0 → target_1 has both ends known (target_0 is not heard).
    assert [(p.x, p.y, p.z) for p in lines.points] == [(1.0, 2.0, 3.0), (4.0, 5.0, 6.0)]


def test_close_pairs_are_red_lines_and_none_deletes_them():
    from builtin_interfaces.msg import Time
    from visualization_msgs.msg import Marker
    agents = {0: ('agent_0', np.array([1.0, 2.0, 3.0])), 1: ('agent_1', np.zeros(3)),
              3: ('agent_3', np.array([1.1, 2.0, 3.0]))}

    def separation(msg):
        return [m for m in msg.markers if m.ns == 'separation']
    # (0, 3) is drawn; (1, 2) is not: agent_2 is not heard.
    msg = markers_msg('map', Time(sec=1), agents, {}, {}, num_agents=4,
                      close_pairs=[(0, 3), (1, 2)])
    (line,) = separation(msg)
    assert (line.type, line.action, line.id) == (Marker.LINE_LIST, Marker.ADD, 0)
    assert (line.color.r, line.color.g) == pytest.approx((1.0, 0.1))
    assert [(p.x, p.y, p.z) for p in line.points] == [(1.0, 2.0, 3.0), (1.1, 2.0, 3.0)]
    (cleared,) = separation(markers_msg('map', Time(sec=1), agents, {}, {}, num_agents=4,
                                        close_pairs=[]))
    assert cleared.action == Marker.DELETE and (cleared.ns, cleared.id) == ('separation', 0)
    assert separation(markers_msg('map', Time(sec=1), agents, {}, {}, num_agents=4)) == []
