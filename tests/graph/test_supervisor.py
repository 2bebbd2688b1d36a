# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""ProcessSupervisor on a real run_nodes whose DDS teardown is stuck."""

import os
import sys
import textwrap

from dot_assign_ros.ros.process import ExitWatchdog
from dot_assign_ros.ros.supervisor import ProcessSupervisor
import pytest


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
