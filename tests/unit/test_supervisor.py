# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""ProcessSupervisor on plain processes (no ROS): escalation and the stacks of a stuck one."""

import os
import signal
import sys
import textwrap
import time

from dot_assign_ros.ros.supervisor import ProcessSupervisor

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
