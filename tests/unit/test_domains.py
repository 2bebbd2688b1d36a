# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Graph-test domains are never shared, within a run or with another run on the machine."""

import subprocess
import sys

from ..domains import hold_domain, TEST_DOMAINS

HOLDER = """
import sys, time
sys.path.insert(0, {root!r})
from tests.domains import hold_domain
held = []
for _ in range({count}):
    context = hold_domain()
    held.append((context, context.__enter__()))
print(' '.join(str(d) for _, d in held), flush=True)
sys.stdin.read()
"""


def test_domains_held_at_once_differ_and_come_back_when_released():
    with hold_domain() as a, hold_domain() as b:
        assert a != b and a in TEST_DOMAINS and b in TEST_DOMAINS
    with hold_domain() as again:
        assert again in TEST_DOMAINS


def test_a_domain_another_process_holds_is_never_handed_out():
    from pathlib import Path
    root = str(Path(__file__).resolve().parents[2])
    holder = subprocess.Popen([sys.executable, '-c', HOLDER.format(root=root, count=10)],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        theirs = {int(d) for d in holder.stdout.readline().split()}
        assert len(theirs) == 10
        ours = []
        for _ in TEST_DOMAINS:                 # every start offset once
            with hold_domain() as domain:
                ours.append(domain)
        # Never one of theirs. Every other domain, unless a third process (another
        # developer's suite on this machine) held it at that moment.
        assert not set(ours) & theirs, (sorted(theirs), ours)
        assert set(ours) <= set(TEST_DOMAINS) - theirs, (sorted(theirs), ours)
        assert ours, ours
    finally:
        holder.communicate('', timeout=30)
