# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""ROS domains for graph tests, never shared between tests or between test runs."""

import contextlib
import fcntl
import itertools
import os
from pathlib import Path
import tempfile

#: ROS_DOMAIN_IDs of the graph tests. Each is held, for as long as a test uses it, by an
#: flock on a file in _DOMAIN_LOCKS, so two test runs on one machine (a developer's and
#: CI's, say) never share a domain; every test takes the next free one after the last.
TEST_DOMAINS = range(10, 100)
_DOMAIN_LOCKS = Path(tempfile.gettempdir()) / 'dot_assign_ros-test-domains'
_NEXT_DOMAIN = itertools.count(os.getpid())


@contextlib.contextmanager
def hold_domain():
    """A ROS_DOMAIN_ID no other test, of this run or of another on this machine, holds."""
    _DOMAIN_LOCKS.mkdir(exist_ok=True)
    start = next(_NEXT_DOMAIN)
    for k in range(len(TEST_DOMAINS)):
        domain = TEST_DOMAINS[(start + k) % len(TEST_DOMAINS)]
        handle = open(_DOMAIN_LOCKS / f'{domain}.lock', 'a')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        try:
            yield domain
        finally:
            handle.close()              # releases the lock
        return
    raise RuntimeError(f'every test domain {TEST_DOMAINS} is held by another test')
