"""What every node of the graph shares: the scenario parameters and state topics.

Each node declares the same scenario parameters, so one ``--params-file`` (or
``-p scenario:=...``) configures the whole graph:

* ``scenario`` (string): a scenario YAML path, or a built-in model name
  (``double_integrator``, ``quadcopter``) for the paper's experiment;
* ``agents``, ``targets``, ``seed`` (int): size and seed of a built-in scenario.
"""

from __future__ import annotations

import threadpoolctl
from rcl_interfaces.msg import ParameterDescriptor

from . import msg_conversions as conv
from .core.scenario import BUILTIN_SCENARIOS, builtin_scenario, load_scenario

__all__ = ['declare_scenario', 'StateChannel', 'state_channel', 'limit_blas_threads',
           'DropCounter']


def declare_scenario(node):
    """Declare the scenario parameters on ``node`` and return the Scenario they name."""
    scenario = node.declare_parameter(
        'scenario', 'double_integrator',
        ParameterDescriptor(description='scenario YAML path, or a built-in model name '
                                        f'{sorted(BUILTIN_SCENARIOS)}')).value
    agents = node.declare_parameter(
        'agents', 5, ParameterDescriptor(description='agents of a built-in scenario')).value
    targets = node.declare_parameter(
        'targets', 0, ParameterDescriptor(description='targets of a built-in scenario '
                                                      '(0: as many as agents)')).value
    seed = node.declare_parameter(
        'seed', 0, ParameterDescriptor(description='seed of a built-in scenario')).value
    if scenario in BUILTIN_SCENARIOS:
        return builtin_scenario(scenario, agents, targets or None, seed)
    return load_scenario(scenario)


class StateChannel:
    """How an entity's exact state travels for its model.

    Models that Odometry holds exactly (the double integrator) use
    ``<entity>/odom``; the others (the quadcopter, whose attitude angles a
    quaternion cannot hold beyond ±π) use ``<entity>/state``, a
    ``sensor_msgs/JointState`` naming each state component.
    """

    def __init__(self, model):
        self.model = model
        self.exact_odometry = conv.odometry_is_exact(model)
        if self.exact_odometry:
            from nav_msgs.msg import Odometry
            self.topic, self.msg_type = 'odom', Odometry
        else:
            from sensor_msgs.msg import JointState
            self.topic, self.msg_type = 'state', JointState

    def to_msg(self, state, stamp_seconds: float, frame_id: str, child_frame_id: str):
        """A message of this channel's type holding ``state`` (d,)."""
        if self.exact_odometry:
            return conv.state_to_odometry(state, self.model, stamp_seconds, frame_id,
                                          child_frame_id)
        return conv.state_to_joint_state(state, self.model, stamp_seconds, frame_id)

    def to_state(self, msg):
        """(state (d,), stamp) of a message on this channel; ConversionError if bad."""
        if self.exact_odometry:
            return conv.odometry_to_state(msg, self.model), msg.header.stamp
        return conv.joint_state_to_state(msg, self.model), msg.header.stamp


def state_channel(model) -> StateChannel:
    return StateChannel(model)


def limit_blas_threads():
    """One BLAS thread: the graph's linear algebra is small (≤ 24 × 24), and
    OpenBLAS on 2 threads is ~10× slower for it when the cores are busy."""
    return threadpoolctl.threadpool_limits(1)


class DropCounter:
    """Counts and logs dropped messages by reason (published as diagnostics)."""

    def __init__(self, logger):
        self.logger = logger
        self.counts: dict = {}

    def drop(self, reason: str, detail: str):
        self.counts[reason] = self.counts.get(reason, 0) + 1
        # Log the first few of each kind in full, then every hundredth.
        n = self.counts[reason]
        if n <= 5 or n % 100 == 0:
            self.logger.warning(f'dropped message ({reason}, #{n}): {detail}')

    @property
    def total(self) -> int:
        return sum(self.counts.values())
