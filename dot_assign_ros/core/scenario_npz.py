# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Scenarios in NumPy ``.npz`` files: the YAML's fields as arrays, for swarms of 10⁵.

A YAML scenario is capped at MAX_FILE_BYTES (2 MiB, about 6000 agents); an ``.npz``
holds the same fields at up to :data:`MAX_NPZ_BYTES`, read with ``allow_pickle=False``.
Each field is one member ``<field>.npy`` (``np.savez(file, agent_states=..., ...)``):

===============================================  ==============================================
``agent_states`` (n, d), ``target_states``        numbers (float or int); in a mixed swarm d is
(m, d), ``target_goals`` (m, d)                   the side's largest state dimension and rows
                                                  are padded with zeros (as Scenario holds them)
``agent_models`` (n,), ``target_models`` (m,)     unicode strings (``np.array(names)``)
``name``                                          a 0-d string
``duration``, ``control_period``,                 0-d numbers (defaults as in YAML when left out)
``capture_radius``, ``replan_period``,
``emd_exponent``, ``safety_radius``
``seed``                                          a 0-d integer; left out: none
``models``                                        a 0-d string, the JSON of YAML's ``models``
                                                  mapping; may be left out when every model
                                                  named is built in
``events``                                        a 0-d string, the JSON of YAML's ``events``
                                                  list; left out: none
===============================================  ==============================================

Before any array is read, the zip directory and every member's ``.npy`` header are checked:
the file and the members' declared sizes at most MAX_NPZ_BYTES, each header's shape and dtype
those of its field and exactly the member's size (so nothing allocates more than the file
declares), no object arrays (a pickle), at most the scenario's entity limit. The values then
go through :meth:`Scenario.from_dict`, the YAML's checks. Every refusal is a ScenarioError
naming the file, the field and the value.
"""

from __future__ import annotations

import json
from pathlib import Path
import zipfile
import zlib

import numpy as np
from numpy.lib import format as npy_format

from .models import BUILTIN_MODELS, model_to_dict
from .scenario_limits import ScenarioError

__all__ = ['MAX_NPZ_BYTES', 'read_npz', 'write_npz']

#: Largest ``.npz`` scenario, on disk and as the sum of its members' declared sizes (bytes):
#: 2·10⁵ entities of 12 states with their goals and model names take about 60 MB.
MAX_NPZ_BYTES = 256 * 1024 * 1024

_STATE_ARRAYS = ('agent_states', 'target_states', 'target_goals')
_NAME_ARRAYS = ('agent_models', 'target_models')
_TEXT = ('name', 'models', 'events')
_NUMBERS = ('duration', 'control_period', 'capture_radius', 'replan_period', 'emd_exponent',
            'safety_radius')
_FIELDS = _STATE_ARRAYS + _NAME_ARRAYS + _TEXT + _NUMBERS + ('seed',)
_KINDS = {**{key: ('fiu', 2, 'numbers') for key in _STATE_ARRAYS},
          **{key: ('U', 1, 'unicode strings') for key in _NAME_ARRAYS},
          **{key: ('U', 0, 'a unicode string') for key in _TEXT},
          **{key: ('fiu', 0, 'a number') for key in _NUMBERS},
          'seed': ('iu', 0, 'an integer')}
_HEADER_READERS = {(1, 0): npy_format.read_array_header_1_0,
                   (2, 0): npy_format.read_array_header_2_0}
#: What a damaged zip member raises while it is read.
_READ_ERRORS = (ValueError, EOFError, OSError, zipfile.BadZipFile, zlib.error)


def _error(message: str) -> ScenarioError:
    return ScenarioError(message)


def read_npz(path, max_entities: int) -> dict:
    """The fields of an ``.npz`` scenario as :meth:`Scenario.from_dict` takes them.

    Parameters
    ----------
    path : str or Path
    max_entities : int
        Most agents + targets accepted, checked from the headers before any array is read.

    Returns
    -------
    dict
        State arrays (float64), model name lists, Python scalars, ``models`` (specs by name)
        and ``events`` (a list).
    """
    path = Path(path)
    where = f'scenario file {str(path)!r}'
    try:
        size = path.stat().st_size
    except OSError as err:
        raise _error(f'cannot read {where}: {err.strerror}') from None
    if size > MAX_NPZ_BYTES:
        raise _error(f'{where} is {size} bytes, larger than the .npz limit of '
                     f'{MAX_NPZ_BYTES} bytes')
    try:
        with zipfile.ZipFile(path) as archive:
            members = _members(archive, where)
            shapes = {key: _check_header(archive, info, key, where)
                      for key, info in members.items()}
            if all(key in shapes for key in _NAME_ARRAYS):
                n, m = (shapes[key][0] for key in _NAME_ARRAYS)
                if n + m > max_entities:
                    raise _error(f'{where}: {n} agents + {m} targets exceed the limit of '
                                 f'{max_entities} entities')
            arrays = {key: _read_member(archive, info, key, where)
                      for key, info in members.items()}
    except (zipfile.BadZipFile, zlib.error, EOFError, OSError) as err:
        raise _error(f'{where} is not a readable .npz (zip) file: {err}') from None
    return _fields(arrays, where)


def _members(archive: zipfile.ZipFile, where: str) -> dict:
    """Field name → ZipInfo; the declared sizes checked against MAX_NPZ_BYTES."""
    members, unknown = {}, []
    for info in archive.infolist():
        key = info.filename[:-len('.npy')] if info.filename.endswith('.npy') else None
        if key not in _FIELDS:
            unknown.append(info.filename)
        elif key in members:
            raise _error(f'{where} holds field {key!r} twice')
        else:
            members[key] = info
    if unknown:
        raise _error(f'{where}: unknown scenario fields {sorted(unknown)} (members are '
                     f'<field>.npy, fields {sorted(_FIELDS)})')
    declared = sum(info.file_size for info in archive.infolist())
    if declared > MAX_NPZ_BYTES:
        largest = max(archive.infolist(), key=lambda info: info.file_size)
        raise _error(f'{where} declares {declared} bytes uncompressed ({largest.filename}: '
                     f'{largest.file_size}), more than the .npz limit of {MAX_NPZ_BYTES} bytes')
    return members


def _check_header(archive, info, key: str, where: str) -> tuple:
    """The shape of member ``key``, after checking its dtype, rank and size from its header."""
    field_where = f'{where}: field {key!r}'
    try:
        with archive.open(info) as stream:
            version = npy_format.read_magic(stream)
            if version not in _HEADER_READERS:
                raise _error(f'{field_where} is a .npy of format version {version}; '
                             f'versions {sorted(_HEADER_READERS)} are read')
            shape, fortran_order, dtype = _HEADER_READERS[version](stream)
            header_bytes = stream.tell()
    except _READ_ERRORS as err:
        raise _error(f'{field_where} cannot be read ({err})') from None
    kinds, ndim, what = _KINDS[key]
    if dtype.hasobject:
        raise _error(f'{field_where} is an object array (dtype {dtype}), which only a '
                     'pickle can hold; a .npz scenario holds numbers and unicode strings')
    if dtype.kind not in kinds or dtype.fields is not None:
        raise _error(f'{field_where} has dtype {dtype}, must hold {what}')
    if len(shape) != ndim:
        raise _error(f'{field_where} has shape {shape}, must be {ndim}-d ({what})')
    data_bytes = int(np.prod(shape, dtype=object)) * dtype.itemsize
    if header_bytes + data_bytes != info.file_size:
        raise _error(f'{field_where} declares shape {shape} of {dtype} ({data_bytes} bytes) '
                     f'in a member of {info.file_size - header_bytes} data bytes')
    return shape


def _read_member(archive, info, key: str, where: str) -> np.ndarray:
    try:
        with archive.open(info) as stream:
            return npy_format.read_array(stream, allow_pickle=False)
    except _READ_ERRORS as err:
        raise _error(f'{where}: field {key!r} cannot be read ({err})') from None


def _fields(arrays: dict, where: str) -> dict:
    """``arrays`` as :meth:`Scenario.from_dict` takes them (missing fields are its to name)."""
    fields = {}
    for key, array in arrays.items():
        if key in _STATE_ARRAYS:
            fields[key] = array.astype(float)
        elif key in _NAME_ARRAYS:
            fields[key] = array.tolist()
        elif key in _NUMBERS or key == 'seed':
            fields[key] = array.item()
        else:
            fields[key] = str(array.item())
    for key in ('models', 'events'):
        if key in fields:
            try:
                fields[key] = json.loads(fields[key])
            except json.JSONDecodeError as err:
                raise _error(f'{where}: field {key!r} is not JSON ({err})') from None
    if 'models' not in fields:
        fields['models'] = _builtin_models(fields, where)
    return fields


def _builtin_models(fields: dict, where: str) -> dict:
    """``models`` of a file that leaves it out: every model it names must be built in."""
    models = {}
    for key in _NAME_ARRAYS:
        for i, name in enumerate(fields.get(key, [])):
            if name not in BUILTIN_MODELS:
                raise _error(f'{where}: {key}[{i}] = {name!r} is not a built-in model '
                             f'({sorted(BUILTIN_MODELS)}) and the file has no field models '
                             '(a JSON string) to define it')
            models[name] = name
    return models


def write_npz(scenario, path) -> Path:
    """Write ``scenario`` as an ``.npz`` that :func:`read_npz` reads back exactly.

    ``models`` is written unless every model is a built-in under its own name, ``seed`` and
    ``events`` only when set. Returns the path (no ``.npz`` is appended).
    """
    path = Path(path)
    models = {key: model_to_dict(model) for key, model in scenario.models.items()}
    fields = {'name': np.array(scenario.name),
              'agent_models': np.array(list(scenario.agent_models), dtype=str),
              'target_models': np.array(list(scenario.target_models), dtype=str),
              **{key: np.asarray(getattr(scenario, key), dtype=float) for key in _STATE_ARRAYS},
              **{key: np.array(getattr(scenario, key)) for key in _NUMBERS}}
    if any(spec != key for key, spec in models.items()):
        fields['models'] = np.array(json.dumps(models))
    if scenario.seed is not None:
        fields['seed'] = np.array(int(scenario.seed))
    if scenario.events:
        fields['events'] = np.array(json.dumps([event.to_dict() for event in scenario.events]))
    with path.open('wb') as stream:
        np.savez(stream, **fields)
    return path
