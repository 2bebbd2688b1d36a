# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""YAML files that may be hostile: scenarios and fleets, read with limits before parsing.

A file is read only up to :data:`MAX_FILE_BYTES` and must be UTF-8; its event stream is
scanned for aliases and deep nesting before anything is built from it (:func:`safe_yaml`).
Every refusal is a :class:`~.scenario_limits.ScenarioError` naming the file and the problem.
"""

from __future__ import annotations

from pathlib import Path

import yaml

from .scenario_limits import ScenarioError

__all__ = ['MAX_FILE_BYTES', 'MAX_YAML_DEPTH', 'safe_yaml', 'read_yaml_file']

#: Largest scenario file read (bytes), checked before parsing. A MAX_ENTITIES
#: quadcopter scenario written by :meth:`~.scenario_data.Scenario.to_yaml` is 0.7 MB.
MAX_FILE_BYTES = 2 * 1024 * 1024

#: Deepest nesting of YAML collections accepted; a scenario needs 4
#: (models → model → matrix → row).
MAX_YAML_DEPTH = 16

_YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def read_yaml_file(path, what: str = 'YAML file'):
    """The data of a YAML file that may be hostile.

    At most MAX_FILE_BYTES of UTF-8, parsed by :func:`safe_yaml`; ScenarioError naming ``what`` and
    the path otherwise.
    """
    path = Path(path)
    where = f'{what} {str(path)!r}'
    try:
        with path.open('rb') as stream:
            # One byte past the limit tells "too big" without reading the rest.
            data = stream.read(MAX_FILE_BYTES + 1)
    except OSError as err:
        raise ScenarioError(f'cannot read {where}: {err}') from None
    if len(data) > MAX_FILE_BYTES:
        raise ScenarioError(f'{where} is larger than the limit of {MAX_FILE_BYTES} bytes')
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as err:
        raise ScenarioError(f'{where} is not UTF-8 text: {err}') from None
    return safe_yaml(text, where)


def safe_yaml(text: str, where: str = 'YAML'):
    """Parse YAML ``text`` that may be hostile; ScenarioError naming the problem.

    Refused before anything is built: aliases (``*name``; an alias bomb expands
    a few hundred bytes to gigabytes), nesting deeper than MAX_YAML_DEPTH (deep
    nesting exhausts the recursion of the constructor) and text longer than
    MAX_FILE_BYTES. Tags beyond YAML's standard types are refused by the safe
    loader itself.
    """
    if len(text) > MAX_FILE_BYTES:
        raise ScenarioError(f'{where} is larger than the limit of {MAX_FILE_BYTES} bytes')
    try:
        depth = 0
        # The event stream (libyaml, iterative) is read first; nothing is built from
        # it, so the checks cost one pass and stop at the first offence.
        for event in yaml.parse(text, Loader=_YAML_LOADER):
            if isinstance(event, yaml.AliasEvent):
                raise ScenarioError(f'{where}: YAML aliases are not allowed (alias '
                                    f'*{event.anchor} at {_mark(event)})')
            if isinstance(event, (yaml.MappingStartEvent, yaml.SequenceStartEvent)):
                depth += 1
                if depth > MAX_YAML_DEPTH:
                    raise ScenarioError(f'{where}: YAML nested deeper than '
                                        f'{MAX_YAML_DEPTH} levels (at {_mark(event)})')
            elif isinstance(event, (yaml.MappingEndEvent, yaml.SequenceEndEvent)):
                depth -= 1
        return yaml.load(text, Loader=_YAML_LOADER)
    except yaml.YAMLError as err:
        raise ScenarioError(f'{where} is not valid YAML: {err}') from None


def _mark(event) -> str:
    mark = event.start_mark
    return f'line {mark.line + 1}, column {mark.column + 1}' if mark else 'unknown position'
