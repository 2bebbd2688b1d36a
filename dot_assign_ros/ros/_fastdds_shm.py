# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The Fast DDS shared-memory files a process owns, and removing them once it is dead.

Fast DDS's shared-memory transport (Fast DDS 2.14, ROS 2 Jazzy) keeps, in ``/dev/shm``:

* one segment per participant, ``fastrtps_<16 hex digits>``, and its lock file
  ``fastrtps_<…>_el``;
* one file per listening port, ``fastrtps_port<N>``, its lock file ``fastrtps_port<N>_el``
  and a POSIX semaphore ``sem.fastrtps_port<N>_mutex``.

The process that created a segment or listens on a port holds an exclusive ``flock`` on
its ``_el`` file as long as it lives (``/proc/locks``: ``FLOCK ADVISORY WRITE``); the
processes that only write into it map it but hold no lock. A process that exits cleanly
removes its files; a SIGKILLed one leaves them, and nothing else removes them: the
``_el`` files a process holds open are the files it owns. A killed process also leaves
its peers' port files behind: each port counts the processes that use it, the killed
one is never uncounted, and the port's owner then exits without removing its file and
semaphore (8 port files and 8 semaphores after one controllers process of a 4-process
graph was killed, 0 after a run without a kill).

So a supervisor records, while a child lives, the ``_el`` files it holds open, and once
the child is dead (and, at the end, every child) removes the files of those whose lock
nobody holds (a new participant may
have taken over a port of the same number: it holds the lock, and its files stay). Files
of other processes, of other runs on this machine, are never touched, stale or not.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path

__all__ = ['SHM_DIR', 'owned_lock_files', 'files_of', 'remove_stale']

SHM_DIR = Path('/dev/shm')
_PREFIX = 'fastrtps_'
_LOCK_SUFFIX = '_el'


def owned_lock_files(pid: int) -> set:
    """The Fast DDS ``_el`` lock files process ``pid`` holds open (empty if it is gone)."""
    found = set()
    fd_dir = Path(f'/proc/{pid}/fd')
    try:
        fds = os.listdir(fd_dir)
    except OSError:
        return found
    for fd in fds:
        try:
            target = os.readlink(fd_dir / fd)
        except OSError:
            continue
        path = Path(target)
        if (path.parent == SHM_DIR and path.name.startswith(_PREFIX)
                and path.name.endswith(_LOCK_SUFFIX)):
            found.add(path)
    return found


def files_of(lock_file: Path) -> list:
    """Every file that belongs with ``lock_file``.

    The segment or port, the lock, and a port's semaphore.
    """
    base = lock_file.name[:-len(_LOCK_SUFFIX)]
    return [SHM_DIR / base, lock_file, SHM_DIR / f'sem.{base}_mutex']


def remove_stale(lock_files) -> list:
    """Remove the files of each of ``lock_files`` that no live process holds.

    Returns the paths removed. Call it only for lock files a dead process held.
    """
    removed = []
    for lock_file in sorted(lock_files):
        if not any(path.exists() for path in files_of(lock_file)):
            continue
        try:
            # Created if its owner removed it but not the port: Fast DDS leaves a port's
            # file and semaphore while it counts another user of the port, and a killed
            # user is never uncounted.
            fd = os.open(lock_file, os.O_RDONLY | os.O_CREAT, 0o644)
        except OSError:
            continue            # not ours to open
        try:
            # Held while removing, so that no participant takes the name over meanwhile.
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            os.close(fd)        # a live process holds it: its files stay
            continue
        try:
            for path in files_of(lock_file):
                try:
                    path.unlink()
                    removed.append(path)
                except OSError:
                    pass        # absent (a port's semaphore may be), or not ours
        finally:
            os.close(fd)
    return removed
