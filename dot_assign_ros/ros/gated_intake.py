# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Messages taken only from the node expected to publish them (by publisher GID)."""

from __future__ import annotations

from .diagnostics import DropCounter
from .publisher_identity import GID_SIZE

__all__ = ['PublisherGate', 'GatedIntake']


class PublisherGate:
    """Accepts a topic's messages only from the publishers of one expected node.

    A message's publisher GID (:func:`subscribe_attributed`) is matched against
    the graph's endpoint info for ``topic``: trusted if that endpoint belongs to
    ``expected`` (a node's fully qualified name, e.g. ``/agent_3/controller``),
    foreign if it belongs to any other node. An endpoint the graph does not name
    yet (discovery lags the data) is neither: :meth:`verdict` says ``None`` and
    the caller may hold the message and ask again (:meth:`verdict` re-reads the
    graph at most every ``recheck`` s per unknown GID).

    ``expected`` empty: the node of the first publisher heard (whose node the graph
    names) becomes the expected one, and every other node is foreign from then on.
    """

    def __init__(self, node, topic: str, expected: str, recheck: float = 0.05):
        self.node = node
        self.topic = topic
        self.expected = expected
        self.recheck = recheck
        self.trusted: set = set()
        self.foreign: dict = {}              # gid → node name
        self.dropped = 0                     # messages from foreign publishers
        self._looked = {}                    # unknown gid → monotonic time of last look

    def verdict(self, gid: bytes):
        """True: the expected node's; False: another node's; None: not known yet."""
        import time
        if gid in self.trusted:
            return True
        if gid in self.foreign:
            self.dropped += 1
            return False
        now = time.monotonic()
        if now - self._looked.get(gid, -1e9) >= self.recheck:
            self._looked[gid] = now
            self._read_graph(gid)
        if gid in self.trusted or gid in self.foreign:
            self._looked.pop(gid, None)
        if gid in self.foreign:
            self.dropped += 1
            return False
        return True if gid in self.trusted else None

    def _read_graph(self, heard: bytes | None = None):
        publishers = []
        for info in self.node.get_publishers_info_by_topic(self.topic):
            if info.node_name.startswith('_NODE_'):     # _NODE_NAME_UNKNOWN_: not named yet
                continue
            name = '/'.join(p for p in (info.node_namespace.strip('/'), info.node_name) if p)
            publishers.append(('/' + name, bytes(info.endpoint_gid)[:GID_SIZE]))
        if not self.expected:
            # The first heard: the node of the publisher of the message asked about.
            self.expected = next((name for name, gid in publishers if gid == heard), '')
            if not self.expected:
                return
            self.node.get_logger().info(f'{self.topic}: taken from {self.expected}, the '
                                        'first publisher heard')
        for name, gid in publishers:
            if name == self.expected:
                self.trusted.add(gid)
            elif gid not in self.foreign:
                self.foreign[gid] = name
                self.node.get_logger().error(
                    f'a second publisher on {self.topic}: {name} (only '
                    f'{self.expected} may publish there); its messages are dropped')

    def diagnostics_entry(self, owner: str):
        """(name, text, counts) for :func:`diagnostics_msg`, or None if no stranger."""
        if not self.foreign:
            return None
        return (f'{owner}: {self.topic}',
                f'foreign publishers {sorted(set(self.foreign.values()))}',
                {'foreign_publishers': len(self.foreign),
                 'dropped_foreign_publisher': self.dropped})


class GatedIntake:
    """A topic's messages through a :class:`PublisherGate`.

    Taken if their publisher is the expected node, dropped (counted as ``foreign_publisher``) if
    another node's, and held if the graph does not name the publisher yet (the newest ``keep``), to
    be decided by :meth:`release` once it does.
    """

    def __init__(self, gate: PublisherGate, drops: DropCounter, keep: int = 1):
        self.gate, self.drops, self.keep = gate, drops, keep
        self.held: list = []              # (gid, what, item)

    def offer(self, gid: bytes, what: str, item, take) -> None:
        """``take(item)`` if ``gid`` is trusted; ``what`` names the message in a drop."""
        verdict = self._vet(gid, what)
        if verdict is None:
            self.held = (self.held + [(gid, what, item)])[-self.keep:]
        elif verdict:
            take(item)

    def release(self, take) -> None:
        """Decide the held messages whose publishers the graph now names."""
        for held in list(self.held):
            gid, what, item = held
            verdict = self._vet(gid, what)
            if verdict is None:
                continue
            self.held.remove(held)
            if verdict:
                take(item)

    def _vet(self, gid, what):
        verdict = self.gate.verdict(gid)
        if verdict is False:
            gate = self.gate
            self.drops.drop('foreign_publisher', f'{what} on {gate.topic} from '
                                                 f'{gate.foreign[gid]}, not {gate.expected}')
        return verdict
