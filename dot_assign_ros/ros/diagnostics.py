# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""What a node reports on ``/diagnostics``.

Its dropped messages, counted by reason; and sim_node's, the separation of the agents
(:class:`SeparationReport`).
"""

from __future__ import annotations

import math
import time

__all__ = ['DropCounter', 'diagnostics_msg', 'SeparationReport']


class DropCounter:
    """Counts and logs dropped messages by reason (published as diagnostics)."""

    #: s between two logged drops after the first of each reason (the counts are on
    #: /diagnostics).
    THROTTLE = 1.0

    def __init__(self, logger, clock=time.monotonic):
        self.logger = logger
        self.counts: dict = {}
        self._clock = clock
        self._logged = -math.inf          # when a drop after the first of its reason was

    def drop(self, reason: str, detail: str):
        n = self.counts[reason] = self.counts.get(reason, 0) + 1
        # The first of each kind in full; after that one a second, throttled here: rclpy's
        # own throttle (throttle_duration_sec) inspects the caller's frame on every call,
        # which cost the live sim 29 % of its time when thousands of commands a second
        # came stale (docs/BENCHMARKS.md, the profile).
        if n > 1:
            now = self._clock()
            if now - self._logged < self.THROTTLE:
                return
            self._logged = now
        self.logger.warning(f'dropped message ({reason}, #{n}): {detail}')

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def as_values(self) -> dict:
        return {f'dropped_{k}': v for k, v in self.counts.items()}


def diagnostics_msg(stamp, entries):
    """A /diagnostics message: ``entries`` is a list of (name, message, counts dict).

    An entry may also be a ready ``DiagnosticStatus`` (:class:`SeparationReport`'s).
    """
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    for entry in entries:
        if isinstance(entry, DiagnosticStatus):
            msg.status.append(entry)
            continue
        name, text, counts = entry
        dropped = sum(v for k, v in counts.items() if k.startswith('dropped_'))
        status = DiagnosticStatus(level=DiagnosticStatus.WARN if dropped else DiagnosticStatus.OK,
                                  name=name, message=text)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in sorted(counts.items())]
        status.values.append(KeyValue(key='dropped_total', value=str(dropped)))
        msg.status.append(status)
    return msg


class SeparationReport:
    """The ``separation`` status of a :class:`~..core.separation.SeparationMonitor`.

    ``owner`` names the node (the status is ``'<owner>: separation'``); ``names`` are the
    agents' names by index. WARN while a pair of active agents is closer than the monitor's
    ``safety_radius`` (> 0): the message names the closest such pair and its distance;
    OK otherwise. Values: ``safety_radius``, ``min_separation`` and ``closest_agents`` so
    far, ``separation_violations`` so far, ``pairs_inside`` (now), and while warning
    ``closest_pair``, ``closest_distance``, ``closest_time`` and ``pairs`` (every pair
    inside, closest first, ``a/b d`` m).
    """

    def __init__(self, owner: str, monitor, names):
        self.name = f'{owner}: separation'
        self.monitor, self.names = monitor, list(names)
        self.reported: frozenset = frozenset()     # the pairs of the last change reported

    def status(self):
        """The status of the pairs inside now."""
        return self._status([(a, b, d, self.monitor.time) for a, b, d in self.monitor.close])

    def changes(self):
        """The status of the pairs inside at any step since the last call, or None.

        None unless that set of pairs differs from the one last reported here: called
        after every world step, it reports each pair coming inside (however briefly) and
        the radius clearing again, once.
        """
        pairs = self.monitor.since_last_look()
        inside = frozenset((a, b) for a, b, _, _ in pairs)
        if inside == self.reported:
            return None
        self.reported = inside
        return self._status(pairs)

    def _status(self, pairs):
        from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
        m, names = self.monitor, self.names
        values = {'safety_radius': m.safety_radius, 'min_separation': m.min_separation,
                  'closest_agents': ' '.join(names[i] for i in m.closest_agents if i >= 0),
                  'separation_violations': m.violations, 'pairs_inside': len(m.close)}
        if pairs:
            a, b, gap, t = pairs[0]
            level = DiagnosticStatus.WARN
            text = (f'{names[a]} and {names[b]} {gap:.3f} m apart, closer than '
                    f'safety_radius {m.safety_radius:g} m ({len(pairs)} '
                    f'pair{"s" if len(pairs) > 1 else ""} inside)')
            values.update(closest_pair=f'{names[a]} {names[b]}', closest_distance=gap,
                          closest_time=t, pairs=', '.join(
                              f'{names[p]}/{names[q]} {d:.3f}' for p, q, d, _ in pairs))
        else:
            level = DiagnosticStatus.OK
            text = (f'closest approach so far {m.min_separation:.3f} m'
                    + (f', none inside safety_radius {m.safety_radius:g} m'
                       if m.safety_radius > 0 else ''))
        status = DiagnosticStatus(level=level, name=self.name, message=text)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        return status
