# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Process supervision for a run: start, signal escalation, exit codes.

:class:`ProcessSupervisor` knows nothing of ROS topics or results; it starts named
processes in their own sessions (so a signal reaches each process's whole group),
stops them in order — SIGINT, then SIGTERM, then SIGKILL after deadlines — even when
interrupts arrive meanwhile, and reports every exit code.

Faults: a process that may die without failing the run (``survivable``: the
controllers, whose agents the sim then marks lost) is recorded in ``died``; any other
process that dies early fails it (:meth:`watch`). What a process killed by a signal
leaves in ``/dev/shm`` (Fast DDS segments and ports) is removed, and only that
(:mod:`._fastdds_shm`).
"""

from __future__ import annotations

import os
from pathlib import Path
import re
import signal
import subprocess
import threading
import time

from . import _fastdds_shm

__all__ = ['ProcessSupervisor', 'SUPERVISOR_PID_VARIABLE', 'TEARDOWN_MARKER', 'backstop_ended',
           'ended_by_watchdog']

# What a node's exit watchdog (process.ExitWatchdog) prints when it ends a stuck
# DDS teardown.
TEARDOWN_MARKER = '[exit watchdog] DDS teardown did not finish'
# The environment variable holding the supervisor's pid in every process it starts.
SUPERVISOR_PID_VARIABLE = 'DOT_ASSIGN_SUPERVISOR_PID'
# What the exit watchdog's backstop (faulthandler.dump_traceback_later) prints: its header,
# e.g. 'Timeout (0:00:09)!', then every thread's stack, the main one in run_nodes' teardown.
_FAULTHANDLER_TIMEOUT = re.compile(
    r'^Timeout \(\d+:\d\d:\d\d(\.\d+)?\)!\n'
    r'(((Current thread|Thread) 0x[0-9a-f]+ \(most recent call first\):|  File .*|)\n)*?'
    r'  File ".*process\.py", line \d+ in run_nodes$', re.MULTILINE)


class ProcessSupervisor:
    """Named processes, each logging to ``log_dir/<name>.log``.

    Parameters
    ----------
    env : dict
        Environment of every process.
    log_dir : Path
    first_to_stop : str, optional
        A process stopped alone, before the others (the recorder: it drains what the
        graph published before anything it records from stops).
    survivable : callable, optional
        ``survivable(name)``: whether process ``name`` may die without failing the run.
    """

    def __init__(self, env: dict, log_dir: Path, first_to_stop: str | None = None,
                 survivable=lambda name: False):
        # A supervised node stops by itself if this process goes (process.StopRequest).
        self.env = dict(env, **{SUPERVISOR_PID_VARIABLE: str(os.getpid())})
        self.log_dir = Path(log_dir)
        self.first_to_stop = first_to_stop
        self.survivable = survivable
        self.commands: dict = {}
        self.processes: dict = {}
        self.restarted: dict = {}
        self.killed: set = set()
        self.stuck: set = set()           # alive after SIGINT and SIGTERM: SIGKILLed at stop
        self.teardown_stuck: set = set()  # ended by their exit watchdog (logged the marker)
        self.died: dict = {}              # survivable processes that died mid-run: code
        self.shm_removed: list = []       # /dev/shm files removed after dead processes
        self._shm_locks: dict = {}        # process name → Fast DDS lock files it held
        self._shm_lock = threading.Lock()
        self._shm_done = threading.Event()
        self._shm_watch = None
        self.interrupts = 0               # KeyboardInterrupts seen while stopping
        self._logs = []
        self._stopped = None
        self._stopping = False
        self._spawn_active = False        # a helper thread is in Popen

    def start(self, name: str, argv=None):
        """Start (or restart, once it has exited) process ``name``; returns its Popen."""
        if self._shm_watch is None:
            # A thread: the processes make their participants seconds after they start,
            # and one may be killed before anyone calls watch().
            self._shm_watch = threading.Thread(target=self._note_shared_memory_loop,
                                               name='shm watch', daemon=True)
            self._shm_watch.start()
        if argv is not None:
            self.commands[name] = list(argv)
        previous = self.processes.get(name)
        if previous is not None and previous.poll() is None:
            raise RuntimeError(f'process {name!r} is still running')
        log = open(self.log_dir / f'{name}.log', 'a')
        self._logs.append(log)
        if previous is not None:
            self.restarted.setdefault(name, []).append(previous.returncode)
        self.killed.discard(name)
        failed = []

        def spawn():
            # Flag first, then look: stop() sets _stopping first, then looks at the flag,
            # so either this spawn sees the stop or the stop waits for this spawn.
            self._spawn_active = True
            try:
                if not self._stopping:
                    self.processes[name] = subprocess.Popen(
                        self.commands[name], env=self.env, stdout=log,
                        stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                        start_new_session=True)
            except OSError as err:
                failed.append(err)
            finally:
                self._spawn_active = False
        # Popen runs in a helper thread: a KeyboardInterrupt (raised in the main thread
        # only) could otherwise land after the fork and before the child is recorded,
        # and stop() would never know of it.
        thread = threading.Thread(target=spawn, name=f'spawn {name}', daemon=True)
        thread.start()
        thread.join()
        if failed:
            raise failed[0]
        return self.processes[name]

    def kill(self, name: str, sig=signal.SIGKILL, timeout: float = 10.0) -> int:
        """Send ``sig`` to one process and wait for it to end; returns its exit code.

        A process ended so is a fault the run was meant to survive: its exit code does
        not fail the run (:meth:`failed`).
        """
        proc = self.processes[name]
        self.killed.add(name)
        self._note_shared_memory(name)
        _signal(proc, sig)
        code = proc.wait(timeout)
        self._release_shared_memory(name)
        return code

    def watch(self) -> str:
        """One look at the processes: why the run has failed, or ''.

        A survivable process that died is recorded in ``died``; any other that died with a non-zero
        code fails the run.
        """
        for name, proc in self.processes.items():
            if proc.poll() is None or name in self.killed or name in self.died:
                continue
            if self.survivable(name):
                self.died[name] = proc.returncode
                self._release_shared_memory(name)
            elif proc.returncode != 0:
                self._release_shared_memory(name)
                what = 'the simulator' if name == 'sim' else name
                return (f'{what} died before the end of the run (exit {proc.returncode}): '
                        'the run failed')
        return ''

    def failed(self, codes: dict) -> dict:
        """The non-zero exit codes among ``codes`` that count as failures.

        Those of processes neither killed on purpose nor survivable and dead
        (:attr:`died`), nor ended cleanly by their exit watchdog's backstop (code 1 under
        faulthandler's ``Timeout`` header: armed for a clean end only, see
        ``process.ExitWatchdog``; reported in :attr:`teardown_stuck`).
        """
        return {n: c for n, c in codes.items()
                if c != 0 and n not in self.killed and n not in self.died
                and not (n in self.teardown_stuck and backstop_ended(c, self._read_log(n)))}

    # ------------------------------------------------------------- dead processes
    def _note_shared_memory(self, name: str):
        """Record the Fast DDS lock files process ``name`` holds (while it lives)."""
        proc = self.processes.get(name)
        if proc is not None and proc.poll() is None:
            held = _fastdds_shm.owned_lock_files(proc.pid)
            if proc.poll() is None:      # not a pid reused after it died
                with self._shm_lock:
                    self._shm_locks.setdefault(name, set()).update(held)

    def _note_shared_memory_loop(self, period: float = 0.5):
        while not self._shm_done.wait(period):
            for name in list(self.processes):
                self._note_shared_memory(name)

    def _release_shared_memory(self, name: str, killed_only: bool = True):
        """Remove the /dev/shm files that process ``name`` left behind if it was killed.

        With ``killed_only`` False (at the end of the run), however it ended. Only its own
        files, and only those no live participant has taken over.
        """
        proc = self.processes.get(name)
        if proc is None or proc.poll() is None or (killed_only and proc.returncode >= 0):
            return
        with self._shm_lock:
            locks = self._shm_locks.pop(name, set())
        self.shm_removed += _fastdds_shm.remove_stale(locks)

    def stop(self, grace: float = 10.0) -> dict:
        """SIGINT every process, escalate to SIGTERM then SIGKILL; return exit codes.

        ``first_to_stop`` goes first, and alone. Calling it again only returns the codes.
        """
        if self._stopped is not None:
            return dict(self._stopped)
        self._stopping = True
        while self._spawn_active:         # a start() that an interrupt cut short
            try:
                time.sleep(0.01)
            except KeyboardInterrupt:
                self.interrupts += 1
        first = self.processes.get(self.first_to_stop)
        if first is not None and first.poll() is None:
            try:
                _signal(first, signal.SIGINT)
                first.wait(grace)
            except subprocess.TimeoutExpired:
                pass
            except KeyboardInterrupt:
                self.interrupts += 1
        for name in self.processes:
            self._note_shared_memory(name)
        procs = list(self.processes.values())
        # Interrupts while stopping (the one that cancelled the run arriving as the run
        # ends, or Ctrl-C pressed again) must not leave processes behind: the first lets
        # the graceful stop go on; the next skips to SIGKILL.
        phases = ((signal.SIGINT, grace), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0))
        phase, sent, deadline = 0, -1, 0.0
        while phase < len(phases) and any(p.poll() is None for p in procs):
            sig, wait_s = phases[phase]
            try:
                if sent < phase:
                    if sig == signal.SIGKILL:
                        self._dump_stacks(procs)
                    sent, deadline = phase, time.monotonic() + wait_s
                    for proc in procs:
                        if proc.poll() is None and not (sig == signal.SIGINT
                                                        and proc is first):
                            _signal(proc, sig)
                for proc in procs:
                    try:
                        proc.wait(max(0.0, deadline - time.monotonic()))
                    except subprocess.TimeoutExpired:
                        pass
                phase += 1
            except KeyboardInterrupt:
                self.interrupts += 1
                if self.interrupts > 1:
                    phase = len(phases) - 1
        for proc in self.processes.values():
            if proc.poll() is None:           # interrupted while sending SIGKILL
                _signal(proc, signal.SIGKILL)
                proc.wait()
        self._shm_done.set()
        # Every process of the run: a killed one leaves its peers' ports behind too.
        for name in self.processes:
            self._release_shared_memory(name, killed_only=False)
        for log in self._logs:
            log.close()
        self._stopped = {name: proc.returncode for name, proc in self.processes.items()}
        self.teardown_stuck = {name for name in self.processes
                               if ended_by_watchdog(self._read_log(name))}
        return dict(self._stopped)

    def _dump_stacks(self, procs):
        """SIGUSR1 to each process still alive; record them in ``stuck``.

        The nodes print their threads' stacks into their logs (see
        ``process.run_nodes``).
        """
        names = {proc: name for name, proc in self.processes.items()}
        alive = [proc for proc in procs if proc.poll() is None]
        for proc in alive:
            self.stuck.add(names[proc])
            try:
                os.kill(proc.pid, signal.SIGUSR1)
            except (ProcessLookupError, PermissionError):
                pass
        if alive:
            time.sleep(0.5)               # faulthandler writes synchronously; let it finish

    def _read_log(self, name: str) -> str:
        path = self.log_dir / f'{name}.log'
        return path.read_text(errors='replace') if path.exists() else ''

    def log_tail(self, name: str, lines: int = 30) -> str:
        return '\n'.join(self._read_log(name).splitlines()[-lines:])


def backstop_ended(code: int, log: str) -> bool:
    """Whether exit ``code`` with ``log`` is a clean end cut short by the watchdog's backstop.

    Exit 1 under faulthandler's ``Timeout`` header: armed for a clean end (code 0) only
    (``process.ExitWatchdog``), so the node's work had ended cleanly.
    """
    return code == 1 and _FAULTHANDLER_TIMEOUT.search(log) is not None


def ended_by_watchdog(log: str) -> bool:
    """Whether a node's log says its exit watchdog ended its stuck teardown."""
    return TEARDOWN_MARKER in log or _FAULTHANDLER_TIMEOUT.search(log) is not None


def _signal(proc, sig):
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass
