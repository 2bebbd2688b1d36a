# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""A node process's life: start, signals, the end of the run, a bounded teardown."""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
import threading
import time


from . import topics
from .executors import make_executor, spin_until
from .publisher_identity import destroy_attributed
from .supervisor import SUPERVISOR_PID_VARIABLE, TEARDOWN_MARKER
from .. import msg_conversions as conv
from ..core.kinds import Executor

__all__ = ['run_nodes', 'RunEnd', 'StopRequest', 'ExitWatchdog', 'TEARDOWN_TIMEOUT']


class RunEnd:
    """Notices the end of the run on the sim's latched ``sim/summary``.

    For a node started on its own (``ros2 run``) to exit with the sim: parameter
    ``exit_when_done`` (:data:`parameter_schema.EXIT_WITH_SIM`), which ``node`` has
    declared (``node.parameters``, from :func:`parameters.declare`).

    ``namespace``: the graph's, if not the node's own (a controller's is its parent).
    Only a summary that decodes counts; true once it has come.
    """

    def __init__(self, node, namespace: str | None = None):
        self.ended = False
        self.enabled = node.parameters['exit_when_done']   # declared from its schema
        if self.enabled:
            from diagnostic_msgs.msg import DiagnosticArray
            name = (topics.SUMMARY.name if namespace is None
                    else topics.SUMMARY.resolve(namespace))
            node.create_subscription(DiagnosticArray, name, self._on_summary,
                                     topics.SUMMARY.profile)

    def _on_summary(self, msg):
        try:
            conv.msg_to_summary(msg)
        except conv.ConversionError:
            return
        self.ended = True

    def __bool__(self) -> bool:
        return self.ended


class StopRequest:
    """SIGINT and SIGTERM as a request to stop spinning, taken between callbacks.

    rclpy's own handlers (``rclpy.init``'s default) act where the signal lands: a
    helper thread shuts the context down under a callback that is still publishing
    (``[FATAL] … publisher's context is invalid``), and SIGINT's KeyboardInterrupt is
    raised inside whatever Python code runs, including rclpy's conversion of a message
    for a callback (``RuntimeError: Unable to convert call argument '0' to Python
    object`` out of ``EventsExecutor.spin_once``). This handler only sets a flag; the
    spin loop sees it after the callback in progress, and the node shuts down in order.

    A process started by a :class:`supervisor.ProcessSupervisor` (its pid in
    :data:`SUPERVISOR_PID_VARIABLE`) is also asked to stop when that parent is gone —
    a runner killed by ``kill -9`` or by a signal it does not handle cannot stop the
    graph's processes (each in its own session), and they would fly on unsupervised.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signal = None
        self.orphaned = False
        self._previous = {}
        parent = os.environ.get(SUPERVISOR_PID_VARIABLE, '')
        self.supervisor_pid = int(parent) if parent.isdigit() else None

    def install(self):
        self._previous = {signum: signal.signal(signum, self._handle)
                          for signum in self.SIGNALS}
        return self

    def uninstall(self):
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}

    def _handle(self, signum, frame):
        self.signal = signum

    def __bool__(self) -> bool:
        if self.signal is None and self.supervisor_pid is not None and not self.orphaned \
                and os.getppid() != self.supervisor_pid:
            # Re-parented: the supervising runner has exited without stopping us.
            self.orphaned = True
            print(f'stopping: the supervising process (pid {self.supervisor_pid}) is gone',
                  file=sys.stderr, flush=True)
        return self.signal is not None or self.orphaned


# s a node's DDS teardown may take (ExitWatchdog); the faulthandler backstop 3 s later
# still comes before the supervisor's SIGTERM (10 s after its SIGINT).
TEARDOWN_TIMEOUT = 6.0


class ExitWatchdog:
    """Bounds a node's DDS teardown: the process exits ``timeout`` s after :meth:`arm`.

    Seen about once in a hundred runs (docs/FAULTS.md): a node whose work had ended
    cleanly (spinning stopped, bag closed) stays in rclpy/Fast DDS teardown, in
    ``Node.destroy_node`` or the participant's deletion, and ignores every signal until
    SIGKILL. Armed when that teardown begins, a daemon thread waits ``timeout`` s; if
    the process is still alive it prints :data:`MARKER` and every thread's stack to
    stderr (the node's log) and exits with the code the node was going to return.
    A teardown stuck in C *holding the GIL* (the case seen) lets no Python thread run:
    then faulthandler's own C thread, armed for a clean end (code 0) only, prints the
    stacks under ``Timeout (…)!`` 3 s later and exits 1, which the supervisor, reading
    that header, takes for what it is (:func:`supervisor.ended_by_watchdog`).
    """

    MARKER = TEARDOWN_MARKER

    def __init__(self, timeout: float):
        self.timeout = timeout

    def arm(self, exit_code: int):
        threading.Thread(target=self._expire, args=(exit_code,), name='exit watchdog',
                         daemon=True).start()
        if exit_code == 0:
            faulthandler.dump_traceback_later(self.timeout + 3.0, exit=True)

    def _expire(self, exit_code: int):
        time.sleep(self.timeout)
        print(f"{self.MARKER} in {self.timeout:g} s; every thread's stack follows; "
              f'exiting with {exit_code} without it', file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stderr.flush()
        os._exit(exit_code)


def run_nodes(prog: str, build, args=None, executor: str = Executor.EVENTS,
              done=lambda nodes: False, finish=None, close=None) -> int:
    """A node executable's whole life; returns its exit code.

    ``rclpy.init(args)``, then ``build(nodes)`` appends the nodes to host (a
    ``ValueError`` or ``OSError`` from it — a bad parameter or scenario file — or rclpy's
    ``ParameterException`` — an override of the wrong type — prints ``prog: message``
    and returns 2), spins them on one executor until ROS shuts
    down, ``done(nodes)`` or SIGINT/SIGTERM (:class:`StopRequest`), and destroys every
    node built, in this thread, before shutting rclpy down: a stop ends the run
    normally (0). ``finish(nodes, executor)`` runs after the spinning while the context
    is still up (the recorder drains there); ``close(node)`` runs for each node before
    it is destroyed. The DDS teardown after the closes is bounded (:class:`ExitWatchdog`).
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions
    stop = StopRequest().install()
    # SIGUSR1 prints every thread's Python stack into the node's log, even when the main
    # thread is stuck in C: the supervisor sends it before it escalates to SIGKILL.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list = []
    rclpy_executor = None
    exit_code = 0
    try:
        rclpy_executor = make_executor(executor)
        try:
            build(nodes)
        except (ValueError, OSError, ParameterException) as err:
            print(f'{prog}: {err}', file=sys.stderr)
            exit_code = 2
            return exit_code
        for node in nodes:
            rclpy_executor.add_node(node)
        spin_until(rclpy_executor, lambda: done(nodes), stop)
        if finish is not None and rclpy.ok():
            finish(nodes, rclpy_executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BaseException:
        exit_code = 1                    # a crash: if the teardown hangs, still a failure
        raise
    finally:
        try:
            for node in nodes:
                if close is not None:
                    close(node)          # the recorder's bag: never cut short
        finally:
            ExitWatchdog(TEARDOWN_TIMEOUT).arm(exit_code)
            # The executor first, while the interpreter is whole: it unregisters the
            # nodes' callbacks and stops its threads. Left to its destructor, that
            # happens during interpreter finalization, after the nodes are gone.
            if rclpy_executor is not None:
                rclpy_executor.shutdown(timeout_sec=5.0)
            for node in nodes:
                destroy_attributed(node)
                node.destroy_node()
            rclpy.try_shutdown()
            # Delete the DDS participant now, in order: rmw_shutdown only flags the
            # context, and left to the interpreter's exit the participant's threads die
            # wherever they are, maybe inside the shared-memory port of a peer still
            # shutting down.
            rclpy.get_default_context().destroy()
            stop.uninstall()
    return exit_code
