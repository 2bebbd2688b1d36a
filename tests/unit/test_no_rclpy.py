# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""The core is pure Python: importing every core module must not pull in rclpy."""

import os
from pathlib import Path
import subprocess
import sys

CORE_MODULES = ('models', 'lqt', 'assignment', 'planning', 'world', 'simulator', 'scenario',
                'kinds', 'run', 'lockstep', 'live', 'live_world', 'fleet', 'sim_timing',
                'scenario_npz', 'scenario_limits', 'scenario_yaml', 'scenario_data',
                'scenario_builtins')
ROOT = Path(__file__).resolve().parents[2]


def test_core_imports_without_rclpy():
    imports = '; '.join(f'import dot_assign_ros.core.{name}' for name in CORE_MODULES)
    code = (f'import sys; {imports}; '
            'leaked = sorted(m for m in sys.modules if m == "rclpy" or m.startswith("rclpy.")); '
            'assert not leaked, leaked; '
            'print("ok", len(sys.modules))')
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join([str(ROOT)] + [p for p in
                                                       [env.get('PYTHONPATH')] if p])
    done = subprocess.run([sys.executable, '-c', code], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith('ok')


def test_core_source_does_not_mention_rclpy_imports():
    """A lazy ``import rclpy`` inside a function would escape the import check above."""
    for name in CORE_MODULES:
        text = (ROOT / 'dot_assign_ros' / 'core' / f'{name}.py').read_text()
        assert 'import rclpy' not in text and 'from rclpy' not in text, name
