"""What every node of the graph shares: the scenario parameters and state topics.

Each node declares the same scenario parameters, so one ``--params-file`` (or
``-p scenario:=...``) configures the whole graph:

* ``scenario`` (string): a scenario YAML path, or a built-in model name
  (``double_integrator``, ``quadcopter``) for the paper's experiment;
* ``agents``, ``targets``, ``seed`` (int): size and seed of a built-in scenario.
"""

from __future__ import annotations

import functools
import sys

import threadpoolctl
from rcl_interfaces.msg import ParameterDescriptor

from . import msg_conversions as conv
from .core.scenario import BUILTIN_SCENARIOS, builtin_scenario, load_scenario

__all__ = ['read_only', 'declare_scenario', 'StateChannel', 'StepBuffer', 'command_frame',
           'diagnostics_msg', 'EXECUTORS', 'make_executor', 'spin_until', 'run_nodes',
           'subscribe_decoded', 'state_channel', 'limit_blas_threads', 'DropCounter']


def read_only(description: str) -> ParameterDescriptor:
    """Descriptor of a parameter read once at start-up: ``ros2 param set`` is refused
    (it would report success and change nothing)."""
    return ParameterDescriptor(description=description, read_only=True)


def declare_scenario(node):
    """Declare the scenario parameters on ``node`` and return the Scenario they name."""
    scenario = node.declare_parameter(
        'scenario', 'double_integrator',
        read_only(description='scenario YAML path, or a built-in model name '
                              f'{sorted(BUILTIN_SCENARIOS)}')).value
    agents = node.declare_parameter(
        'agents', 5, read_only(description='agents of a built-in scenario')).value
    targets = node.declare_parameter(
        'targets', 0, read_only(description='targets of a built-in scenario '
                                            '(0: as many as agents)')).value
    seed = node.declare_parameter(
        'seed', 0, read_only(description='seed of a built-in scenario')).value
    if scenario in BUILTIN_SCENARIOS:
        return builtin_scenario(scenario, agents, targets or None, seed)
    return _load_cached(scenario)


@functools.lru_cache(maxsize=4)
def _load_cached(path: str):
    # Many controller nodes share one process and one scenario file.
    return load_scenario(path)


def subscribe_decoded(node, msg_type, topic: str, callback, qos_profile):
    """``node.create_subscription`` whose messages rosbags decodes from the CDR bytes.

    The subscription takes the bytes (``raw=True``) and rosbags' decoder turns them
    into a dataclass with the message's fields: for the messages a lockstep step
    moves many of, that is 2-4.5x cheaper than rclpy's conversion, which builds every
    nested message twice (``benchmarks/bench_messages.py``). Bytes that do not decode
    reach ``callback`` as a :class:`conv.ConversionError`, for it to drop and count.
    """
    from .bag_io import typestore
    store = typestore()
    typename = conv.ros_type_name(msg_type)

    def on_bytes(data):
        try:
            msg = store.deserialize_cdr(data, typename)
        except Exception as err:          # rosbags raises several kinds on bad bytes
            msg = conv.ConversionError(f'{typename} on {topic}: undecodable CDR '
                                       f'({type(err).__name__}: {err})')
        callback(msg)
    return node.create_subscription(msg_type, topic, on_bytes, qos_profile, raw=True)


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

    def subscribe(self, node, topic: str, callback, qos_profile):
        """Subscribe ``callback(msg)`` to ``topic`` (:func:`subscribe_decoded`)."""
        return subscribe_decoded(node, self.msg_type, topic, callback, qos_profile)

    def to_msg(self, state, stamp_seconds: float, frame_id: str, child_frame_id: str):
        """A message of this channel's type holding ``state`` (d,)."""
        if self.exact_odometry:
            return conv.state_to_odometry(state, self.model, stamp_seconds, frame_id,
                                          child_frame_id)
        return conv.state_to_joint_state(state, self.model, stamp_seconds, frame_id)

    def to_state(self, msg, frame_id: str = 'map', child_frame_id: str | None = None):
        """(state (d,), stamp) of a message on this channel; ConversionError if bad.

        The header's ``frame_id`` must be the world frame and, for Odometry with a
        ``child_frame_id`` given, the body frame must be the expected entity's.
        """
        if isinstance(msg, conv.ConversionError):
            raise msg
        if msg.header.frame_id != frame_id:
            raise conv.ConversionError(f'{self.msg_type.__name__}.header.frame_id is '
                                       f'{msg.header.frame_id!r}, expected {frame_id!r}')
        if self.exact_odometry:
            if child_frame_id is not None and msg.child_frame_id != child_frame_id:
                raise conv.ConversionError(f'Odometry.child_frame_id is '
                                           f'{msg.child_frame_id!r}, expected '
                                           f'{child_frame_id!r}')
            return conv.odometry_to_state(msg, self.model), msg.header.stamp
        return conv.joint_state_to_state(msg, self.model), msg.header.stamp


class StepBuffer:
    """The last few states of one entity, by step: a stray message (a stale or
    future stamp) cannot push out the state a step is waiting for."""

    def __init__(self, size: int = 4):
        self.size = size
        self.states: dict = {}

    def put(self, step: int, state):
        self.states[step] = state
        if len(self.states) > self.size:
            for old in sorted(self.states)[:-self.size]:
                del self.states[old]

    def get(self, step: int):
        return self.states.get(step)

    def clear(self):
        self.states.clear()


def state_channel(model) -> StateChannel:
    return StateChannel(model)


def command_frame(model, agent: str, world_frame: str = 'map') -> str:
    """Frame of an agent's command: accelerations of the double integrator are in the
    world frame; the quadcopter's wrench acts on its body."""
    if conv.command_message_type(model).__name__ == 'AccelStamped':
        return world_frame
    return f'{agent}/base_link'


def diagnostics_msg(stamp, entries):
    """A /diagnostics message: ``entries`` is a list of (name, message, counts dict)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    for name, text, counts in entries:
        dropped = sum(v for k, v in counts.items() if k.startswith('dropped_'))
        status = DiagnosticStatus(level=DiagnosticStatus.WARN if dropped else DiagnosticStatus.OK,
                                  name=name, message=text)
        status.values = [KeyValue(key=k, value=str(v)) for k, v in sorted(counts.items())]
        status.values.append(KeyValue(key='dropped_total', value=str(dropped)))
        msg.status.append(status)
    return msg


EXECUTORS = ('events', 'single')


def make_executor(name: str = 'events'):
    """``events``: rclpy.experimental.EventsExecutor (C++, several times less overhead per
    callback); ``single``: rclpy's SingleThreadedExecutor."""
    if name == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if name == 'single':
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()
    raise ValueError(f'executor must be one of {EXECUTORS}, got {name!r}')


def spin_until(executor, done=lambda: False):
    """Spin until ROS shuts down or ``done()``.

    Uses ``spin_once`` in a loop: on this rclpy, ``EventsExecutor.spin()`` stops
    dispatching and ignores SIGINT once nodes create subscriptions from callbacks.
    """
    import rclpy
    while rclpy.ok() and not done():
        try:
            executor.spin_once(timeout_sec=0.1)
        except RuntimeError as error:
            # The EventsExecutor may fail a dispatch while SIGINT shuts the context down,
            # and shuts the context down only on its next spin: give it that spin.
            _raise_unless_shutting_down(executor, error)
            return


def _raise_unless_shutting_down(executor, error, spins: int = 2) -> None:
    """Return if a few more spins find the context shut down; else raise ``error``."""
    import rclpy
    for _ in range(spins):
        if not rclpy.ok():
            return
        try:
            executor.spin_once(timeout_sec=0.05)
        except RuntimeError:
            pass
    if rclpy.ok():
        raise error


def run_nodes(prog: str, build, args=None, executor: str = 'events',
              done=lambda nodes: False) -> int:
    """A node executable's whole life; returns its exit code.

    ``rclpy.init(args)``, then ``build(nodes)`` appends the nodes to host (a
    ``ValueError`` or ``OSError`` from it — a bad parameter or scenario file — prints
    ``prog: message`` and returns 2), spins them on one executor until ROS shuts
    down or ``done(nodes)``, and destroys every node built, even after Ctrl-C or an
    external shutdown (which end the run normally: 0).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    rclpy.init(args=args)
    nodes: list = []
    rclpy_executor = None
    try:
        with limit_blas_threads():
            rclpy_executor = make_executor(executor)
            try:
                build(nodes)
            except (ValueError, OSError) as err:
                print(f'{prog}: {err}', file=sys.stderr)
                return 2
            for node in nodes:
                rclpy_executor.add_node(node)
            spin_until(rclpy_executor, lambda: done(nodes))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        # The executor first, while the interpreter is whole: it unregisters the nodes'
        # callbacks and stops its threads. Left to its destructor, that happens during
        # interpreter finalization, after the nodes are gone.
        if rclpy_executor is not None:
            rclpy_executor.shutdown(timeout_sec=5.0)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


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

    def as_values(self) -> dict:
        return {f'dropped_{k}': v for k, v in self.counts.items()}
