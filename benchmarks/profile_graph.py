#!/usr/bin/env python3
# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Where a graph step's time goes: a py-spy profile of every process, by kind of work.

    python benchmarks/profile_graph.py [--rate 100] [--out FILE] -- dot-assign run ...
    python benchmarks/profile_graph.py --raw FILE.txt --out FILE.json   # classify again

Needs py-spy (``pip install py-spy``: a measuring tool, not a dependency of the package).
Runs the command under ``py-spy record --subprocesses --nonblocking --format raw`` (the
collapsed stacks of every Python process it starts, sampled ``--rate`` times a second;
idle threads are not sampled, so the shares are of each process's busy time) and sorts
every sample of the sim, the assignment node and the controller processes by the
innermost frame of the package or of rclpy that it is in:

* **decode**: reading received states and commands (``msg_codec`` readers,
  ``StateChannel.to_state``, ``CommandChannel.to_command``, their ``msg_conversions``
  rules, rosbags' or rclpy's deserializers);
* **encode**: building the bytes sent (``msg_codec`` encoders, ``StateEncoder``,
  ``CommandEncoder``, the fields they take from ``msg_conversions``);
* **DDS**: rclpy's ``Publisher.publish`` and the takes of received messages (rmw and
  Fast DDS below them, which a Python profile cannot see into);
* **executor**: rclpy's executors, tasks, timers, clocks, and the node's callbacks'
  dispatch; the EventsExecutor's ``spin`` (C++: it takes each message from rmw and
  calls back into Python);
* **native**: busy threads with no Python frame at all (the EventsExecutor's C++ timer
  thread, rmw and Fast DDS threads that hold a Python thread state);
* **compute**: ``dot_assign_ros.core`` (the controllers' control law, the sim's world
  step, the assignment's planning);
* **node code**: the rest of the package (the nodes' callbacks, gates, drops,
  diagnostics, the step buffers).

Samples with an import, a node's, publisher's or subscription's construction or
destruction anywhere in their stack are start-up and shutdown, counted apart.

Prints a markdown table of shares per process and writes the counts to ``--out``
(``benchmarks/results/profile.json``), with the raw profile beside it (``.txt``; kept in
the repository gzipped, which ``--raw`` reads too).
"""

from __future__ import annotations

import argparse
import datetime
import gzip
import json
import os
from pathlib import Path
import re
import shutil
import subprocess
import sys

HERE = Path(__file__).resolve().parent
CATEGORIES = ('decode', 'encode', 'DDS', 'executor', 'native', 'compute', 'node code')
SETUP = 'start-up and shutdown'

# A function as py-spy names it: ``name``, ``Class.name`` or ``outer.<locals>.name``.
_ANY = r'.'


def _named(*names) -> str:
    return r'(^|\.)(' + '|'.join(names) + r')$'


# (category, file pattern, function pattern), tried for each frame from the innermost out;
# the first frame that matches any rule decides the sample.
RULES = [
    ('decode', r'msg_codec\.py', _named('read', 'decode', '_string', '_floats', '_uint32',
                                        '_fail', 'check_finite')),
    ('encode', r'msg_codec\.py', _ANY),
    ('decode', r'ros/channels\.py', _named('to_state', '_to_world_state', '_bytes_to_state',
                                           '_read', 'to_command', 'to_pose', 'decode_command',
                                           'on_bytes', '_check_frames',
                                           'state_in_model_frame')),
    ('encode', r'ros/channels\.py', _named('encode', 'publish')),
    ('decode', r'msg_conversions/', r'(_to_state|to_command|fields_to_command|stamp_to_seconds|'
                                    r'stamp_to_step|_stamp_ns|_finite_axes|_check_unit_norm|'
                                    r'_zyx_angles|measurement|_command_problem|'
                                    r'odometry_is_exact|is_message_of|_is_quadcopter)$'),
    ('encode', r'msg_conversions/', r'(odometry_fields|command_fields|stamp_parts|'
                                    r'joint_state_position|state_to_\w+|command_to_msg|_vector|'
                                    r'_states|_set_xyz|_set_stamp|to_stamp)$'),
    ('decode', r'rosbags/', _ANY),
    ('decode', r'rclpy/serialization\.py', r'deserialize'),
    ('encode', r'rclpy/serialization\.py', _ANY),
    ('DDS', r'rclpy/publisher\.py', _named('publish', 'wait_for_all_acked')),
    ('DDS', r'ros/publisher_identity\.py', _named('take_data')),
    ('DDS', r'ctypes/', _ANY),
    ('executor', r'rclpy/', _ANY),
    ('executor', r'ros/executors\.py', _ANY),          # the EventsExecutor's spin (C++)
    ('executor', r'ros/process\.py', _named('__bool__')),       # the spin loop's stop check
    ('executor', r'ros/publisher_identity\.py', _ANY),         # its Waitable protocol
    ('compute', r'dot_assign_ros/core/', _ANY),
    ('node code', r'dot_assign_ros/', _ANY),
]
_RULES = [(c, re.compile(f), re.compile(g)) for c, f, g in RULES]
FRAME = re.compile(r'^(?P<function>.*) \((?P<file>[^():]*)(:\d+)?\)$')
# A sample with one of these anywhere in its stack is start-up or shutdown: importing,
# building or destroying nodes, publishers, subscriptions, services and parameters.
_SETUP = re.compile(r'^(_find_and_load|.*(^|\.)(__init__|create_publisher|create_subscription|'
                    r'create_timer|create_service|create_client|destroy|destroy_node|'
                    r'declare_parameters?|_start_service|subscribe_attributed|'
                    r'add_node|shutdown|try_shutdown)) \(')


def classify(frames) -> str:
    """The category of one sample (frames outermost first), or SETUP."""
    if any(_SETUP.match(frame) for frame in frames):
        return SETUP
    python = False
    for frame in reversed(frames):
        match = FRAME.match(frame)
        if not match:
            continue
        python = True
        function, path = match['function'], match['file']
        for category, file_rule, function_rule in _RULES:
            if file_rule.search(path) and function_rule.search(function):
                return category
    return 'executor' if python else 'native'


def process_name(frame: str) -> str | None:
    """'sim', 'assignment', 'controllers', or None (the runner) from a process frame."""
    if not frame.startswith('process '):
        return None
    for name, word in (('sim', 'sim_node'), ('assignment', 'assignment_node'),
                       ('controllers', 'controller')):
        if word in frame:
            return name
    return None


def tally(lines) -> dict:
    """{process: {category: samples}} of py-spy's raw (collapsed) lines."""
    counts: dict = {}
    for line in lines:
        line = line.rstrip('\n')
        if not line or ' ' not in line:
            continue
        stack, _, count = line.rpartition(' ')
        frames = stack.split(';')
        name = next((n for n in map(process_name, frames[:2]) if n), None)
        if name is None:
            continue
        per = counts.setdefault(name, dict.fromkeys(CATEGORIES + (SETUP,), 0))
        per[classify(frames)] += int(count)
    return counts


def table(counts: dict) -> str:
    """Shares of each process's samples while it stepped (start-up and shutdown apart)."""
    lines = ['| process | samples stepping (start-up, shutdown) | ' + ' | '.join(CATEGORIES)
             + ' |', '|---|---|' + '---|' * len(CATEGORIES)]
    for name in ('sim', 'controllers', 'assignment'):
        per = counts.get(name)
        if not per:
            continue
        total = sum(per[c] for c in CATEGORIES)
        lines.append(f'| {name} | {total} ({per[SETUP]}) | ' + ' | '.join(
            f'{100 * per[c] / max(total, 1):.1f} %' for c in CATEGORIES) + ' |')
    return '\n'.join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--rate', type=int, default=100, help='samples per s')
    parser.add_argument('--out', default=str(HERE / 'results' / 'profile.json'))
    parser.add_argument('--raw', help='classify this saved raw profile instead of running')
    parser.add_argument('command', nargs=argparse.REMAINDER)
    args = parser.parse_args(argv)
    out = Path(args.out)
    raw = Path(args.raw) if args.raw else out.with_suffix('.txt')
    command = [c for c in args.command if c != '--']
    if not args.raw:
        if not command:
            parser.error('give the command to profile after --')
        spy = shutil.which('py-spy') or str(Path(sys.executable).with_name('py-spy'))
        if command[0] == 'dot-assign':
            command[0] = str(Path(sys.executable).with_name('dot-assign'))
        load = os.getloadavg()[0]
        subprocess.run([spy, 'record', '--subprocesses', '--nonblocking', '--format', 'raw',
                        '--rate', str(args.rate), '-o', str(raw), '--', *command], check=False)
    text = (gzip.decompress(raw.read_bytes()).decode() if raw.suffix == '.gz'
            else raw.read_text())
    counts = tally(text.splitlines())
    if args.raw and out.exists():            # re-classified: the run's record, new counts
        record = json.loads(out.read_text())
        record['samples'] = counts
        out.write_text(json.dumps(record, indent=2))
    if not args.raw:
        record = {'date': datetime.datetime.now(datetime.timezone.utc).isoformat(
                      timespec='seconds'),
                  'command': ' '.join(['dot-assign' if 'dot-assign' in command[0] else
                                       command[0], *command[1:]]),
                  'rate': args.rate, 'load_average_before': load,
                  'load_average_after': os.getloadavg()[0], 'samples': counts,
                  'raw': raw.name}
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(record, indent=2))
    print(table(counts))
    return 0


if __name__ == '__main__':
    sys.exit(main())
