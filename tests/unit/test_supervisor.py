# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""ProcessSupervisor on plain processes (no ROS): escalation and the stacks of a stuck one."""

import os
import signal
import sys
import textwrap
import time

from dot_assign_ros.ros.process import ExitWatchdog
from dot_assign_ros.ros.supervisor import ProcessSupervisor
import pytest

# A process that takes SIGINT and SIGTERM as requests (as every node does) and then
# never returns to look at them: what a node stuck in C at shutdown looks like.
_STUCK = textwrap.dedent("""
    import faulthandler, signal, sys, time
    signal.signal(signal.SIGINT, lambda *a: None)
    signal.signal(signal.SIGTERM, lambda *a: None)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    print('ready', flush=True)
    def stuck_in_shutdown():
        while True:
            time.sleep(60)
    stuck_in_shutdown()
""")


def _wait_for_line(path, text, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if path.exists() and text in path.read_text():
            return True
        time.sleep(0.05)
    return False


def test_a_process_stuck_at_stop_is_killed_and_its_stacks_are_in_its_log(tmp_path):
    supervisor = ProcessSupervisor(dict(os.environ), tmp_path)
    supervisor.start('stuck', [sys.executable, '-c', _STUCK])
    supervisor.start('polite', [sys.executable, '-c',
                                'import time; print("ready", flush=True); time.sleep(60)'])
    assert _wait_for_line(tmp_path / 'stuck.log', 'ready')
    assert _wait_for_line(tmp_path / 'polite.log', 'ready')
    codes = supervisor.stop(grace=0.5)
    assert codes == {'stuck': -signal.SIGKILL, 'polite': -signal.SIGINT}
    assert supervisor.stuck == {'stuck'}
    log = (tmp_path / 'stuck.log').read_text()
    assert 'in stuck_in_shutdown' in log, log


def _teardown_stuck(exit_code: int, hold_gil: bool) -> str:
    # A real run_nodes whose node never finishes destroy_node: in Python's sleep (the GIL
    # free), or in C holding the GIL (a ctypes.PyDLL call keeps it). Exit code 2 is a node
    # whose build failed after it had made a node.
    hang = 'ctypes.PyDLL(None).sleep(60)' if hold_gil else 'time.sleep(60)'
    return textwrap.dedent(f"""
        import ctypes, sys, time
        from rclpy.node import Node
        from dot_assign_ros.ros import process
        process.TEARDOWN_TIMEOUT = 0.5
        class StuckNode(Node):
            def destroy_node(self):
                stuck_in_teardown()
        def stuck_in_teardown():
            {hang}
        def build(nodes):
            nodes.append(StuckNode('stuck'))
            if {exit_code} == 2:
                raise ValueError('a bad parameter')
        sys.exit(process.run_nodes('stuck', build, [], done=lambda nodes: True))
    """)


@pytest.mark.parametrize('exit_code', [0, 2])
def test_a_stuck_teardown_ends_with_the_nodes_exit_code_and_its_stacks(tmp_path, exit_code):
    supervisor = ProcessSupervisor(dict(os.environ), tmp_path)
    proc = supervisor.start('node', [sys.executable, '-c', _teardown_stuck(exit_code, False)])
    assert proc.wait(30) == exit_code
    codes = supervisor.stop()
    assert codes == {'node': exit_code}
    assert supervisor.failed(codes) == ({} if exit_code == 0 else {'node': exit_code})
    log = (tmp_path / 'node.log').read_text()
    assert ExitWatchdog.MARKER in log and 'in stuck_in_teardown' in log, log
    assert supervisor.teardown_stuck == {'node'}


def test_a_teardown_stuck_holding_the_gil_is_ended_by_the_backstop(tmp_path):
    supervisor = ProcessSupervisor(dict(os.environ), tmp_path)
    proc = supervisor.start('node', [sys.executable, '-c', _teardown_stuck(0, True)])
    assert proc.wait(30) == 1                       # faulthandler's exit code
    codes = supervisor.stop()
    assert supervisor.failed(codes) == {}           # armed for a clean end only
    log = (tmp_path / 'node.log').read_text()
    assert ExitWatchdog.MARKER not in log           # the Python thread never ran
    assert 'Timeout (0:00:03.500000)!' in log and 'in stuck_in_teardown' in log, log
    assert supervisor.teardown_stuck == {'node'}


def test_a_clean_exit_is_not_taken_for_a_stuck_one(tmp_path):
    supervisor = ProcessSupervisor(dict(os.environ), tmp_path)
    script = ('from dot_assign_ros.ros.process import ExitWatchdog\n'
              'ExitWatchdog(timeout=5.0).arm(0)\nprint("Timeout (0:00:01)!")\n')
    proc = supervisor.start('node', [sys.executable, '-c', script])
    assert proc.wait(30) == 0
    supervisor.stop()
    assert supervisor.teardown_stuck == set()


def test_a_crash_with_a_stuck_teardown_still_fails(tmp_path):
    # Exit code 1 under faulthandler's header is not excused without the watchdog's arming
    # for a clean end: a node that crashed (code 1) and printed a Timeout line still fails.
    supervisor = ProcessSupervisor(dict(os.environ), tmp_path)
    script = 'import sys\nprint("Timeout (0:00:01)!")\nsys.exit(1)\n'
    proc = supervisor.start('node', [sys.executable, '-c', script])
    assert proc.wait(30) == 1
    codes = supervisor.stop()
    assert supervisor.failed(codes) == {'node': 1}
