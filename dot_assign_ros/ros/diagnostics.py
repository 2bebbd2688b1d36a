# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""What a node reports on ``/diagnostics``: its dropped messages, counted by reason."""

from __future__ import annotations

__all__ = ['DropCounter', 'diagnostics_msg']


class DropCounter:
    """Counts and logs dropped messages by reason (published as diagnostics)."""

    def __init__(self, logger):
        self.logger = logger
        self.counts: dict = {}

    def drop(self, reason: str, detail: str):
        n = self.counts[reason] = self.counts.get(reason, 0) + 1
        # The first of each kind in full; after that rclpy's throttle (one a second): the
        # counts are on /diagnostics.
        text = f'dropped message ({reason}, #{n}): {detail}'
        if n == 1:
            self.logger.warning(text)
        else:
            self.logger.warning(text, throttle_duration_sec=1.0)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def as_values(self) -> dict:
        return {f'dropped_{k}': v for k, v in self.counts.items()}


def diagnostics_msg(stamp, entries):
    """A /diagnostics message: ``entries`` is a list of (name, message, counts dict)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    for name, text, counts in entries:
        dropped = sum(v for k, v in counts.items() if k.startswith('dropped_'))
        status = DiagnosticStatus(level=DiagnosticStatus.WARN if dropped else DiagnosticStatus.OK,
                                  name=name, message=text)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in sorted(counts.items())]
        status.values.append(KeyValue(key='dropped_total', value=str(dropped)))
        msg.status.append(status)
    return msg
