# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""World frame conventions: ENU (REP-103, the models' own) and NED (PX4), states and inputs.

The models are written in ENU (x east, y north, z up). A fleet with ``frame: ned`` talks to
a world whose numbers are NED (x north, y east, z down): its states are converted to ENU
as they come in, and its commands to NED as they go out, so no bridge node is needed.

The axes map ``(x, y, z) ↦ (y, x, −z)`` is a proper rotation (det +1, 180° about the
north-east diagonal) and its own inverse, so one map serves both ways. Each model state
and input is converted by its name:

* world vectors ``x y z``, ``vx vy vz``, ``ax ay az`` (states or inputs) and the
  quadcopter's body velocity ``u v w`` (the world velocity at the linearization):
  ``(a, b, c) ↦ (b, a, −c)``;
* small-angle attitudes ``phi theta psi`` (rotations about x, y, z at the linearization)
  and rates ``p q r`` / ``wx wy wz``, and torques ``tau_x tau_y tau_z`` (axial vectors: a
  rotation maps them as vectors): ``(φ, θ, ψ) ↦ (θ, φ, −ψ)``;
* a thrust ``f_t`` along z: ``f_t ↦ −f_t``.

This is an exact linear change of coordinates of the linear model (T A T⁻¹, T B S⁻¹ is the
model in NED axes). It is not PX4's attitude convention (ZYX angles of an FRD body, whose
ψ = 0 faces north: 90° of yaw and a body flip away from the linearization); a state or
input with another name cannot be converted and is refused (:func:`check_convertible`).
"""

from __future__ import annotations

import numpy as np

from .models import LinearModel, ModelError

__all__ = ['FrameError', 'ENU', 'NED', 'AXES', 'check_convertible', 'state_map',
           'input_map', 'states_to_enu', 'states_from_enu', 'inputs_to_enu',
           'inputs_from_enu']

ENU = 'enu'
NED = 'ned'

#: ENU ↔ NED axes (its own inverse).
AXES = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])

#: Name triples converted as vectors (:data:`AXES`), in (x, y, z) order.
_TRIPLES = (('x', 'y', 'z'), ('vx', 'vy', 'vz'), ('ax', 'ay', 'az'), ('u', 'v', 'w'),
            ('phi', 'theta', 'psi'), ('p', 'q', 'r'), ('wx', 'wy', 'wz'),
            ('tau_x', 'tau_y', 'tau_z'))
#: Scalars along z (a thrust): negated.
_ALONG_Z = ('f_t',)


class FrameError(ModelError):
    """A model whose states or inputs the frame conversion cannot map exactly."""


def _map(names: tuple, what: str, model: LinearModel) -> np.ndarray:
    """The (n, n) ENU ↔ NED matrix of a vector with components ``names``."""
    names = tuple(names)
    n = len(names)
    T = np.zeros((n, n))
    done = set()
    for triple in _TRIPLES:
        present = [name in names for name in triple]
        if not any(present):
            continue
        if not all(present):
            raise FrameError(f'model {model.name!r}: its {what} {",".join(names)} have '
                             f'{",".join(t for t, p in zip(triple, present) if p)} without '
                             f'{",".join(t for t, p in zip(triple, present) if not p)}: a '
                             'frame conversion needs the whole (x, y, z) triple')
        index = [names.index(t) for t in triple]
        T[np.ix_(index, index)] = AXES
        done.update(triple)
    for name in _ALONG_Z:
        if name in names:
            T[names.index(name), names.index(name)] = -1.0
            done.add(name)
    unknown = [name for name in names if name not in done]
    if unknown:
        raise FrameError(
            f'model {model.name!r}: cannot convert its {what} {",".join(unknown)} between '
            f'ENU and NED; convertible names: {", ".join(" ".join(t) for t in _TRIPLES)}, '
            f'{", ".join(_ALONG_Z)}')
    return T


def state_map(model: LinearModel) -> np.ndarray:
    """T (d, d): x_NED = T x_ENU and x_ENU = T x_NED (T = T⁻¹); FrameError if impossible."""
    return _map(model.state_names, 'states', model)


def input_map(model: LinearModel) -> np.ndarray:
    """S (du, du): u_NED = S u_ENU and back (S = S⁻¹); FrameError if impossible."""
    return _map(model.input_names, 'inputs', model)


def check_convertible(model: LinearModel) -> None:
    """FrameError naming the model and the names unless its states and inputs convert."""
    state_map(model)
    input_map(model)


def states_to_enu(model: LinearModel, states: np.ndarray, frame: str) -> np.ndarray:
    """States (..., d) of a ``frame`` world in the model's ENU."""
    states = np.asarray(states, dtype=float)
    return states if _checked(frame) == ENU else states @ state_map(model).T


def states_from_enu(model: LinearModel, states: np.ndarray, frame: str) -> np.ndarray:
    """States (..., d) in ENU as a ``frame`` world writes them."""
    return states_to_enu(model, states, frame)


def inputs_to_enu(model: LinearModel, inputs: np.ndarray, frame: str) -> np.ndarray:
    """Inputs (..., du) of a ``frame`` world in the model's ENU."""
    inputs = np.asarray(inputs, dtype=float)
    return inputs if _checked(frame) == ENU else inputs @ input_map(model).T


def inputs_from_enu(model: LinearModel, inputs: np.ndarray, frame: str) -> np.ndarray:
    """Inputs (..., du) in ENU as a ``frame`` world takes them (commands out)."""
    return inputs_to_enu(model, inputs, frame)


def _checked(frame: str) -> str:
    if frame not in (ENU, NED):
        raise FrameError(f'frame = {frame!r} must be {ENU!r} or {NED!r}')
    return frame
