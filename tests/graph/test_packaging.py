# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Packaging: colcon builds the package and every executable is where ``ros2 run`` looks.

``ros2 run <pkg> <exe>`` (ros2cli's ``ros2run.api``) takes
``ament_index_python.get_package_prefix(pkg)``, walks ``<prefix>/lib/<pkg>`` and runs the
file named ``<exe>`` there if ``os.access(path, os.X_OK)``. These tests repeat exactly that
lookup, for a colcon install and for the pip-installed venv, without importing any node
module.
"""

import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

REPO = Path(__file__).resolve().parents[2]
PACKAGE = 'dot_assign_ros'
NODE_EXECUTABLES = ('sim_node', 'assignment_node', 'controller_node', 'controllers', 'recorder',
                    'markers_node')
EXECUTABLES = NODE_EXECUTABLES + ('dot-assign',)
#: A hang guard for colcon build (s; it takes about 20 s here): speed is no test's business.
COLCON_BUILD_TIMEOUT_S = 600.0


def _colcon():
    """Return the colcon beside this interpreter (or on PATH), or skip."""
    path = os.pathsep.join([os.path.dirname(sys.executable), os.environ.get('PATH', '')])
    colcon = shutil.which('colcon', path=path)
    if colcon is None:
        pytest.skip('colcon is not installed (requirements.txt installs '
                    'colcon-common-extensions)')
    return colcon


def _colcon_env(tmp):
    """Environment for colcon that ignores the user's ~/.colcon defaults."""
    env = dict(os.environ)
    env['COLCON_HOME'] = str(tmp / 'colcon_home')
    return env


def _run(cmd, *, cwd, env, timeout):
    result = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True,
                            timeout=timeout)
    assert result.returncode == 0, (
        f'{" ".join(map(str, cmd))} exited {result.returncode}\n'
        f'--- stdout\n{result.stdout}\n--- stderr\n{result.stderr}')
    return result


def _ros2_run_lookup(package, executable):
    """Return the path ``ros2 run package executable`` would run (ros2run.api's logic)."""
    from ament_index_python.packages import get_package_prefix

    base_path = os.path.join(get_package_prefix(package), 'lib', package)
    matches = []
    for dirpath, dirnames, filenames in os.walk(base_path):
        dirnames[:] = sorted(d for d in dirnames if not d.startswith('.'))
        for filename in filenames:
            path = os.path.join(dirpath, filename)
            if filename == executable and os.access(path, os.X_OK):
                matches.append(path)
    assert len(matches) == 1, f'{executable}: {len(matches)} executables in {base_path}'
    return matches[0]


@pytest.fixture(scope='module')
def colcon_build(tmp_path_factory):
    """``colcon build`` of the repository into a temporary workspace: its install base."""
    colcon = _colcon()
    tmp = tmp_path_factory.mktemp('colcon')
    _run([colcon, '--log-base', tmp / 'log', 'build',
          '--base-paths', REPO,
          '--build-base', tmp / 'build',
          '--install-base', tmp / 'install'],
         cwd=tmp, env=_colcon_env(tmp), timeout=COLCON_BUILD_TIMEOUT_S)
    return {'install': tmp / 'install'}


def test_colcon_lists_an_ament_python_package(tmp_path):
    result = _run([_colcon(), '--log-base', os.devnull, 'list', '--base-paths', REPO],
                  cwd=tmp_path, env=_colcon_env(tmp_path), timeout=120)
    rows = [line.split('\t') for line in result.stdout.splitlines()]
    assert [(row[0], row[-1]) for row in rows] == [(PACKAGE, '(ros.ament_python)')], (
        result.stdout)


def test_colcon_install_has_package_manifest_and_index(colcon_build):
    prefix = colcon_build['install'] / PACKAGE
    assert (prefix / 'share/ament_index/resource_index/packages' / PACKAGE).is_file()
    assert (prefix / 'share' / PACKAGE / 'package.xml').is_file()
    # The example fleet files README's "Task your own robots" names, as the scenarios.
    for folder in ('scenarios', 'fleets'):
        shipped = sorted(p.name for p in (REPO / PACKAGE / folder).glob('*.yaml'))
        installed = sorted(p.name for p in (prefix / 'share' / PACKAGE / folder).glob('*.yaml'))
        assert shipped and installed == shipped, (folder, installed, shipped)


@pytest.mark.parametrize('executable', EXECUTABLES)
def test_ros2_run_finds_colcon_installed_executable(colcon_build, executable, monkeypatch):
    prefix = colcon_build['install'] / PACKAGE
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    path = _ros2_run_lookup(PACKAGE, executable)
    assert path == str(prefix / 'lib' / PACKAGE / executable)
    # The launcher hands over to the console script colcon wrote to <prefix>/bin.
    console_script = prefix / 'bin' / executable
    assert console_script.is_file() and os.access(console_script, os.X_OK)


@pytest.mark.parametrize('executable', EXECUTABLES)
def test_pip_install_layout(executable, monkeypatch):
    """The venv running these tests (``make venv``: ``pip install .``) is an ament prefix."""
    prefix = Path(sys.prefix)
    if not (prefix / 'share/ament_index/resource_index/packages' / PACKAGE).is_file():
        pytest.skip(f'{PACKAGE} is not pip-installed into {prefix}')
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(prefix))
    assert _ros2_run_lookup(PACKAGE, executable) == str(prefix / 'lib' / PACKAGE / executable)
    console_script = prefix / 'bin' / executable
    assert console_script.is_file() and os.access(console_script, os.X_OK)


def test_launcher_execs_the_console_script_with_all_arguments(tmp_path):
    """scripts/ros2run_launcher replaces itself with <prefix>/bin/<its own name>."""
    lib = tmp_path / 'prefix' / 'lib' / PACKAGE
    bin_dir = tmp_path / 'prefix' / 'bin'
    lib.mkdir(parents=True)
    bin_dir.mkdir()
    launcher = lib / 'sim_node'
    shutil.copy2(REPO / 'scripts' / 'ros2run_launcher', launcher)
    fake = bin_dir / 'sim_node'
    fake.write_text('#!/bin/sh\nprintf "%s\\n" "$0" "$@"\nexit 7\n')
    fake.chmod(0o755)

    result = subprocess.run([str(launcher), 'a b', '--ros-args', '-p', 'x:=1'],
                            capture_output=True, text=True, timeout=30)
    assert result.returncode == 7
    ran, *argv = result.stdout.splitlines()
    assert Path(ran).resolve() == fake
    assert argv == ['a b', '--ros-args', '-p', 'x:=1']
