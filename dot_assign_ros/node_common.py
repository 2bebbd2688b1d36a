# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""What every node of the graph shares: the scenario parameters and state topics.

Each node declares the same scenario parameters, so one ``--params-file`` (or
``-p scenario:=...``) configures the whole graph:

* ``scenario`` (string): a scenario YAML path, or a built-in model name
  (``double_integrator``, ``quadcopter``) for the paper's experiment;
* ``agents``, ``targets``, ``seed`` (int): size and seed of a built-in scenario.
"""

from __future__ import annotations

import faulthandler
import functools
import math
import os
import signal
import sys
import threading
import time

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.waitable import NumberOfEntities, Waitable
import threadpoolctl

from . import msg_conversions as conv
from . import topics
from .core.kinds import Executor, Timing, values
from .core.scenario import builtin_scenario, BUILTIN_SCENARIOS, load_scenario
from .supervisor import SUPERVISOR_PID_VARIABLE, TEARDOWN_MARKER

__all__ = ['read_only', 'declare_scenario', 'declare_timing', 'declare_fleet', 'resolve_topic',
           'StateChannel', 'StepBuffer', 'command_frame', 'decode_command',
           'diagnostics_msg', 'make_executor', 'spin_until', 'run_nodes',
           'subscribe_decoded', 'subscribe_attributed', 'destroy_attributed', 'PublisherGate',
           'GatedIntake',
           'limit_blas_threads', 'DropCounter', 'offer_live_state', 'StopRequest',
           'ExitWatchdog', 'RunEnd', 'STALL_LOOKS']

# A gap between a node's periodic checks this many periods long is the node's own stall
# (core.run.StallWatch): what arrived meanwhile is still queued, and no one is lost for it.
STALL_LOOKS = 5


def read_only(description: str) -> ParameterDescriptor:
    """Descriptor of a parameter read once at start-up.

    ``ros2 param set`` is refused (it would report success and change nothing).
    """
    return ParameterDescriptor(description=description, read_only=True)


def declare_scenario(node, default: str = 'double_integrator',
                     description: str = 'scenario YAML path, or a built-in model name'):
    """Declare the scenario parameters on ``node`` and return the Scenario they name.

    The parameters are read only: the graph is built from them at start-up. Returns None
    if ``scenario`` is ''.
    """
    scenario = node.declare_parameter(
        'scenario', default,
        read_only(description=f'{description} {sorted(BUILTIN_SCENARIOS)}')).value
    agents = node.declare_parameter(
        'agents', 5, read_only(description='agents of a built-in scenario')).value
    targets = node.declare_parameter(
        'targets', 0, read_only(description='targets of a built-in scenario '
                                            '(0: as many as agents)')).value
    seed = node.declare_parameter(
        'seed', 0, read_only(description='seed of a built-in scenario')).value
    if not scenario:
        return None
    if scenario in BUILTIN_SCENARIOS:
        return builtin_scenario(scenario, agents, targets or None, seed)
    return _load_cached(scenario)


def enum_parameter(name: str, value: str, kind):
    """Parameter ``name``'s ``value`` as a member of the StrEnum ``kind``.

    ValueError naming the parameter, the choices and the value otherwise.
    """
    if value not in values(kind):
        raise ValueError(f'parameter {name} must be one of {values(kind)}, got {value!r}')
    return kind(value)


def declare_timing(node) -> Timing:
    """Declare and validate the ``timing`` parameter (read only): lockstep or live."""
    timing = node.declare_parameter(
        'timing', Timing.LOCKSTEP.value,
        read_only(description=f'{values(Timing)}: lockstep = step by step with sim_node '
                              '(deterministic); live = on timers, against any world')).value
    return enum_parameter('timing', timing, Timing)


def declare_command_delay(node, period: float) -> float:
    """Declare ``command_delay`` (read only, s); < 0 (the default) means one ``period``.

    The time from a controller's tick to the world holding its command: the controllers
    compensate it (:class:`core.live.LiveController`), and the assignment node carries
    each agent's state under the commands it heard, each held from its stamp + this delay.
    Give both nodes the same value.
    """
    command_delay = node.declare_parameter(
        'command_delay', -1.0,
        read_only(description='s: expected time from a tick to the world holding its '
                              'command, compensated (core.live.LiveController); '
                              '< 0: one control period')).value
    if not math.isfinite(command_delay):
        raise ValueError(f'parameter command_delay must be finite, got {command_delay}')
    return period if command_delay < 0 else float(command_delay)


def declare_fleet(node):
    """Declare ``fleet`` and the scenario parameters; return the Fleet to task.

    The fleet file's, else the one the scenario implies (:func:`core.fleet.fleet_of`).
    """
    from .core.fleet import fleet_of, load_fleet
    path = node.declare_parameter(
        'fleet', '', read_only(description='fleet YAML path (live timing); empty: the '
                                           'fleet the scenario implies')).value
    scenario = declare_scenario(node)
    if path:
        fleet = load_fleet(path)
        unwired = fleet.not_yet_wired()
        if unwired:
            raise ValueError(f'fleet {path}: the nodes do not run {", ".join(unwired)} yet '
                             '(docs/VEHICLES.md)')
        return fleet
    if scenario is None:
        raise ValueError('parameters fleet and scenario are both empty: name one')
    return fleet_of(scenario)


def resolve_topic(name: str, namespace: str) -> str:
    """A fleet topic's fully qualified name.

    Absolute as given, relative in ``namespace`` (the graph's, '' for the root), so remapping rules
    match it as usual.
    """
    return name if name.startswith('/') else f'{namespace.rstrip("/")}/{name}'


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

    def __init__(self, model, msg_type: str | None = None):
        self.model = model
        # A fleet may name the type (live timing); else it is the sim's, by the model.
        self.exact_odometry = (conv.odometry_is_exact(model) if msg_type is None
                               else msg_type == 'nav_msgs/msg/Odometry')
        if self.exact_odometry:
            from nav_msgs.msg import Odometry
            self.topic, self.msg_type = topics.ODOM, Odometry
        else:
            from sensor_msgs.msg import JointState
            self.topic, self.msg_type = topics.STATE, JointState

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
    """The last few states of one entity, by step.

    A stray message (a stale or future stamp) cannot push out the state a step is waiting for.
    """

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


def command_frame(model, agent: str, world_frame: str = 'map') -> str:
    """Frame of an agent's command: accelerations of the double integrator are in the world frame.

    The quadcopter's wrench acts on its body.
    """
    if conv.command_message_type(model).__name__ == 'AccelStamped':
        return world_frame
    return f'{agent}/base_link'


def decode_command(msg, model, agent: str, world_frame: str = 'map'):
    """The input u (du,) of agent's command ``msg`` (:func:`msg_conversions.msg_to_command`).

    ConversionError if undecodable, bad, or not in :func:`command_frame`.
    """
    if isinstance(msg, conv.ConversionError):      # undecodable bytes
        raise msg
    u = conv.msg_to_command(msg, model)
    frame = command_frame(model, agent, world_frame)
    if msg.header.frame_id != frame:
        raise conv.ConversionError(f'{conv.command_message_type(model).__name__}'
                                   f'.header.frame_id is {msg.header.frame_id!r}, '
                                   f'expected {frame!r}')
    return u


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


def make_executor(name: str = Executor.EVENTS):
    """The executor called ``name``: ``events`` or ``single``.

    ``events``: rclpy.experimental.EventsExecutor (C++, several times less overhead per
    callback); ``single``: rclpy's SingleThreadedExecutor.
    """
    if name == Executor.EVENTS:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if name == Executor.SINGLE:
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()
    raise ValueError(f'executor must be one of {values(Executor)}, got {name!r}')


class RunEnd:
    """Notices the end of the run on the sim's latched ``sim/summary``.

    For a node started on its own (``ros2 run``) to exit with the sim: parameter
    ``exit_when_done``.

    ``namespace``: the graph's, if not the node's own (a controller's is its parent).
    Only a summary that decodes counts; true once it has come.
    """

    def __init__(self, node, namespace: str | None = None):
        self.ended = False
        self.enabled = node.declare_parameter(
            'exit_when_done', True,
            read_only(description="exit once the sim's sim/summary says the run has "
                                  'ended')).value
        if self.enabled:
            from diagnostic_msgs.msg import DiagnosticArray
            name = (topics.SUMMARY.name if namespace is None
                    else topics.SUMMARY.resolve(namespace))
            node.create_subscription(DiagnosticArray, name, self._on_summary,
                                     topics.SUMMARY.profile)

    def _on_summary(self, msg):
        try:
            conv.msg_to_summary(msg)
        except conv.ConversionError:
            return
        self.ended = True

    def __bool__(self) -> bool:
        return self.ended


class StopRequest:
    """SIGINT and SIGTERM as a request to stop spinning, taken between callbacks.

    rclpy's own handlers (``rclpy.init``'s default) act where the signal lands: a
    helper thread shuts the context down under a callback that is still publishing
    (``[FATAL] … publisher's context is invalid``), and SIGINT's KeyboardInterrupt is
    raised inside whatever Python code runs, including rclpy's conversion of a message
    for a callback (``RuntimeError: Unable to convert call argument '0' to Python
    object`` out of ``EventsExecutor.spin_once``). This handler only sets a flag; the
    spin loop sees it after the callback in progress, and the node shuts down in order.

    A process started by a :class:`supervisor.ProcessSupervisor` (its pid in
    :data:`SUPERVISOR_PID_VARIABLE`) is also asked to stop when that parent is gone —
    a runner killed by ``kill -9`` or by a signal it does not handle cannot stop the
    graph's processes (each in its own session), and they would fly on unsupervised.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.signal = None
        self.orphaned = False
        self._previous = {}
        parent = os.environ.get(SUPERVISOR_PID_VARIABLE, '')
        self.supervisor_pid = int(parent) if parent.isdigit() else None

    def install(self):
        self._previous = {signum: signal.signal(signum, self._handle)
                          for signum in self.SIGNALS}
        return self

    def uninstall(self):
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous = {}

    def _handle(self, signum, frame):
        self.signal = signum

    def __bool__(self) -> bool:
        if self.signal is None and self.supervisor_pid is not None and not self.orphaned \
                and os.getppid() != self.supervisor_pid:
            # Re-parented: the supervising runner has exited without stopping us.
            self.orphaned = True
            print(f'stopping: the supervising process (pid {self.supervisor_pid}) is gone',
                  file=sys.stderr, flush=True)
        return self.signal is not None or self.orphaned


# s a node's DDS teardown may take (ExitWatchdog); the faulthandler backstop 3 s later
# still comes before the supervisor's SIGTERM (10 s after its SIGINT).
TEARDOWN_TIMEOUT = 6.0


class ExitWatchdog:
    """Bounds a node's DDS teardown: the process exits ``timeout`` s after :meth:`arm`.

    Seen about once in a hundred runs (docs/FAULTS.md): a node whose work had ended
    cleanly (spinning stopped, bag closed) stays in rclpy/Fast DDS teardown, in
    ``Node.destroy_node`` or the participant's deletion, and ignores every signal until
    SIGKILL. Armed when that teardown begins, a daemon thread waits ``timeout`` s; if
    the process is still alive it prints :data:`MARKER` and every thread's stack to
    stderr (the node's log) and exits with the code the node was going to return.
    A teardown stuck in C *holding the GIL* (the case seen) lets no Python thread run:
    then faulthandler's own C thread, armed for a clean end (code 0) only, prints the
    stacks under ``Timeout (…)!`` 3 s later and exits 1, which the supervisor, reading
    that header, takes for what it is (:func:`supervisor.ended_by_watchdog`).
    """

    MARKER = TEARDOWN_MARKER

    def __init__(self, timeout: float):
        self.timeout = timeout

    def arm(self, exit_code: int):
        threading.Thread(target=self._expire, args=(exit_code,), name='exit watchdog',
                         daemon=True).start()
        if exit_code == 0:
            faulthandler.dump_traceback_later(self.timeout + 3.0, exit=True)

    def _expire(self, exit_code: int):
        time.sleep(self.timeout)
        print(f"{self.MARKER} in {self.timeout:g} s; every thread's stack follows; "
              f'exiting with {exit_code} without it', file=sys.stderr, flush=True)
        faulthandler.dump_traceback(file=sys.stderr, all_threads=True)
        sys.stderr.flush()
        os._exit(exit_code)


def offer_live_state(store, key, name: str, channel, msg, frame: str, now: float,
                     horizon: float, drops) -> float | None:
    """Decode a live state and offer it to ``store`` (a :class:`core.live.NewestStates`).

    Returns its stamp (s), or None after dropping and counting it (``drops``, a
    :class:`DropCounter`): undecodable (``bad_state``), stamped more than ``horizon`` s
    after ``now`` (``future_stamp``; not checked while the clock reads 0), or not newer
    than ``key``'s newest (``stale_stamp``).
    """
    try:
        state, stamp = channel.to_state(msg, frame)
        t = conv.stamp_to_seconds(stamp)
    except conv.ConversionError as err:
        drops.drop('bad_state', f'{name}: {err}')
        return None
    if now > 0 and t > now + horizon:
        drops.drop('future_stamp', f'{name} state stamped {t:.6f} s, now is {now:.6f} s')
        return None
    if not store.offer(key, t, state):
        drops.drop('stale_stamp', f'{name} state stamped {t:.6f} s, not after the newest '
                                  f'({store.stamp(key):.6f} s)')
        return None
    return t


def spin_until(executor, done=lambda: False, stop=None):
    """Spin until ROS shuts down, ``done()`` or ``stop`` (a :class:`StopRequest`).

    Uses ``spin_once`` in a loop: on this rclpy, ``EventsExecutor.spin()`` stops
    dispatching and ignores SIGINT once nodes create subscriptions from callbacks.
    """
    import rclpy
    while rclpy.ok() and not stop and not done():
        executor.spin_once(timeout_sec=0.1)


def run_nodes(prog: str, build, args=None, executor: str = Executor.EVENTS,
              done=lambda nodes: False, finish=None, close=None) -> int:
    """A node executable's whole life; returns its exit code.

    ``rclpy.init(args)``, then ``build(nodes)`` appends the nodes to host (a
    ``ValueError`` or ``OSError`` from it — a bad parameter or scenario file — prints
    ``prog: message`` and returns 2), spins them on one executor until ROS shuts
    down, ``done(nodes)`` or SIGINT/SIGTERM (:class:`StopRequest`), and destroys every
    node built, in this thread, before shutting rclpy down: a stop ends the run
    normally (0). ``finish(nodes, executor)`` runs after the spinning while the context
    is still up (the recorder drains there); ``close(node)`` runs for each node before
    it is destroyed. The DDS teardown after the closes is bounded (:class:`ExitWatchdog`).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions
    stop = StopRequest().install()
    # SIGUSR1 prints every thread's Python stack into the node's log, even when the main
    # thread is stuck in C: the supervisor sends it before it escalates to SIGKILL.
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list = []
    rclpy_executor = None
    exit_code = 0
    try:
        with limit_blas_threads():
            rclpy_executor = make_executor(executor)
            try:
                build(nodes)
            except (ValueError, OSError) as err:
                print(f'{prog}: {err}', file=sys.stderr)
                exit_code = 2
                return exit_code
            for node in nodes:
                rclpy_executor.add_node(node)
            spin_until(rclpy_executor, lambda: done(nodes), stop)
            if finish is not None and rclpy.ok():
                finish(nodes, rclpy_executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BaseException:
        exit_code = 1                    # a crash: if the teardown hangs, still a failure
        raise
    finally:
        try:
            for node in nodes:
                if close is not None:
                    close(node)          # the recorder's bag: never cut short
        finally:
            ExitWatchdog(TEARDOWN_TIMEOUT).arm(exit_code)
            # The executor first, while the interpreter is whole: it unregisters the
            # nodes' callbacks and stops its threads. Left to its destructor, that
            # happens during interpreter finalization, after the nodes are gone.
            if rclpy_executor is not None:
                rclpy_executor.shutdown(timeout_sec=5.0)
            for node in nodes:
                destroy_attributed(node)
                node.destroy_node()
            rclpy.try_shutdown()
            # Delete the DDS participant now, in order: rmw_shutdown only flags the
            # context, and left to the interpreter's exit the participant's threads die
            # wherever they are, maybe inside the shared-memory port of a peer still
            # shutting down.
            rclpy.get_default_context().destroy()
            stop.uninstall()
    return exit_code


def limit_blas_threads():
    """One BLAS thread: the graph's linear algebra is small (≤ 24 × 24).

    OpenBLAS on 2 threads is ~10× slower for it when the cores are busy.
    """
    return threadpoolctl.threadpool_limits(1)


class DropCounter:
    """Counts and logs dropped messages by reason (published as diagnostics)."""

    def __init__(self, logger):
        self.logger = logger
        self.counts: dict = {}

    def drop(self, reason: str, detail: str):
        n = self.counts[reason] = self.counts.get(reason, 0) + 1
        # The first of each kind in full; after that rclpy's throttle (one a second): the
        # counts are on /diagnostics.
        text = f'dropped message ({reason}, #{n}): {detail}'
        if n == 1:
            self.logger.warning(text)
        else:
            self.logger.warning(text, throttle_duration_sec=1.0)

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    def as_values(self) -> dict:
        return {f'dropped_{k}': v for k, v in self.counts.items()}


# ------------------------------------------------------------ who published a message
# rclpy 7.1 (Jazzy) gives a subscription callback its MessageInfo as a dict of
# timestamps and sequence numbers only: rmw's publisher_gid is dropped. The
# subscription below takes each message itself, through rcl's C API, with the
# whole rmw_message_info_t (layout of rmw 7.3, Jazzy: a 16-byte GID).

_GID_SIZE = 16          # RMW_GID_STORAGE_SIZE
_RCL_RET_OK, _RCL_RET_SUBSCRIPTION_TAKE_FAILED = 0, 401


@functools.lru_cache(maxsize=1)
def _rcl():
    """ctypes bindings for taking a serialized message with its rmw message info."""
    import ctypes

    class Gid(ctypes.Structure):
        _fields_ = [('implementation_identifier', ctypes.c_char_p),
                    ('data', ctypes.c_uint8 * _GID_SIZE)]

    class MessageInfo(ctypes.Structure):
        _fields_ = [('source_timestamp', ctypes.c_int64),
                    ('received_timestamp', ctypes.c_int64),
                    ('publication_sequence_number', ctypes.c_uint64),
                    ('reception_sequence_number', ctypes.c_uint64),
                    ('publisher_gid', Gid), ('from_intra_process', ctypes.c_bool)]

    class Allocator(ctypes.Structure):
        _fields_ = [('allocate', ctypes.c_void_p), ('deallocate', ctypes.c_void_p),
                    ('reallocate', ctypes.c_void_p), ('zero_allocate', ctypes.c_void_p),
                    ('state', ctypes.c_void_p)]

    class Bytes(ctypes.Structure):          # rcutils_uint8_array_t
        _fields_ = [('buffer', ctypes.POINTER(ctypes.c_uint8)),
                    ('buffer_length', ctypes.c_size_t), ('buffer_capacity', ctypes.c_size_t),
                    ('allocator', Allocator)]

    # rclpy has loaded both libraries already: dlopen returns those.
    rcl, rcutils = ctypes.CDLL('librcl.so'), ctypes.CDLL('librcutils.so')
    rcutils.rcutils_get_default_allocator.restype = Allocator
    rcutils.rcutils_uint8_array_init.argtypes = [ctypes.POINTER(Bytes), ctypes.c_size_t,
                                                 ctypes.POINTER(Allocator)]
    rcutils.rcutils_uint8_array_init.restype = ctypes.c_int32
    rcutils.rcutils_uint8_array_fini.argtypes = [ctypes.POINTER(Bytes)]
    rcutils.rcutils_uint8_array_fini.restype = ctypes.c_int32
    rcl.rcl_take_serialized_message.argtypes = [ctypes.c_void_p, ctypes.POINTER(Bytes),
                                                ctypes.POINTER(MessageInfo), ctypes.c_void_p]
    rcl.rcl_take_serialized_message.restype = ctypes.c_int32
    return ctypes, rcl, rcutils, Bytes, MessageInfo


def subscribe_attributed(node, msg_type, topic: str, callback, qos_profile,
                         decoder: str = 'rosbags'):
    """A subscription whose ``callback(msg, publisher_gid)`` learns who published each message.

    ``publisher_gid``: 16 bytes, as in the graph's endpoint info.

    ``decoder``: ``rosbags`` (as :func:`subscribe_decoded`: cheap, a dataclass) or
    ``rclpy`` (an rclpy message, which can be republished). Undecodable bytes reach
    ``callback`` as a :class:`conv.ConversionError`. Works under every executor
    (it is a Waitable holding one rcl subscription).
    """
    return _AttributedSubscription(node, msg_type, topic, callback, qos_profile, decoder)


class _AttributedSubscription(Waitable):

    def __init__(self, node, msg_type, topic, callback, qos_profile, decoder):
        from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
        from rclpy.type_support import check_is_valid_msg_type
        super().__init__(node.default_callback_group)
        check_is_valid_msg_type(msg_type)
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, msg_type, topic,
                                              qos_profile.get_c_qos_profile())
        self.topic = topic
        self.callback = callback
        self._decode = self._decoder(msg_type, decoder)
        ctypes, _, rcutils, Bytes, MessageInfo = _rcl()
        self._bytes, self._info = Bytes(), MessageInfo()
        allocator = rcutils.rcutils_get_default_allocator()
        if rcutils.rcutils_uint8_array_init(ctypes.byref(self._bytes), 512,
                                            ctypes.byref(allocator)) != 0:
            raise MemoryError('cannot allocate a message buffer')
        self._index = None
        self._destroyed = False
        self._node = node
        node.add_waitable(self)

    def _decoder(self, msg_type, decoder):
        typename = conv.ros_type_name(msg_type)
        if decoder == 'rosbags':
            from .bag_io import typestore
            store = typestore()
            return lambda data: store.deserialize_cdr(data, typename)
        if decoder == 'rclpy':
            from rclpy.serialization import deserialize_message
            return lambda data: deserialize_message(data, msg_type)
        raise ValueError(f'decoder must be rosbags or rclpy, got {decoder!r}')

    # The Waitable protocol (rclpy.waitable): one subscription in the wait set.
    def get_num_entities(self):
        return NumberOfEntities(num_subs=1)

    def add_to_wait_set(self, wait_set):
        if self._destroyed:
            return
        with self.handle:
            self._index = wait_set.add_subscription(self.handle)

    def is_ready(self, wait_set):
        return (self._index is not None and not self._destroyed
                and wait_set.is_ready('subscription', self._index))

    def take_data(self):
        if self._destroyed:
            return None
        ctypes, rcl, _, _, _ = _rcl()
        with self.handle:
            ret = rcl.rcl_take_serialized_message(self.handle.pointer,
                                                  ctypes.byref(self._bytes),
                                                  ctypes.byref(self._info), None)
        if ret == _RCL_RET_SUBSCRIPTION_TAKE_FAILED:
            return None
        if ret != _RCL_RET_OK:
            raise RuntimeError(f'rcl_take_serialized_message on {self.topic} returned {ret}')
        return (ctypes.string_at(self._bytes.buffer, self._bytes.buffer_length),
                bytes(self._info.publisher_gid.data))

    async def execute(self, taken):
        if taken is None:
            return
        data, gid = taken
        try:
            msg = self._decode(data)
        except Exception as err:          # either decoder raises several kinds on bad bytes
            msg = conv.ConversionError(f'{self.topic}: undecodable CDR '
                                       f'({type(err).__name__}: {err})')
        self.callback(msg, gid)

    def destroy(self):
        """Remove from the node and free the rcl subscription and the buffer (once).

        Node.destroy_node leaves waitables alone, and this one holds the node (and so
        the context and its DDS participant) alive until it goes: see
        :func:`destroy_attributed`. Call after the executor has let go of the node.
        """
        if self._destroyed:
            return
        self._destroyed = True
        ctypes, _, rcutils, _, _ = _rcl()
        if self in list(self._node.waitables):
            self._node.remove_waitable(self)
        self.handle.destroy_when_not_in_use()
        rcutils.rcutils_uint8_array_fini(ctypes.byref(self._bytes))


def destroy_attributed(node) -> None:
    """Destroy the :func:`subscribe_attributed` subscriptions of ``node``."""
    for waitable in list(node.waitables):
        if isinstance(waitable, _AttributedSubscription):
            waitable.destroy()


class PublisherGate:
    """Accepts a topic's messages only from the publishers of one expected node.

    A message's publisher GID (:func:`subscribe_attributed`) is matched against
    the graph's endpoint info for ``topic``: trusted if that endpoint belongs to
    ``expected`` (a node's fully qualified name, e.g. ``/agent_3/controller``),
    foreign if it belongs to any other node. An endpoint the graph does not name
    yet (discovery lags the data) is neither: :meth:`verdict` says ``None`` and
    the caller may hold the message and ask again (:meth:`verdict` re-reads the
    graph at most every ``recheck`` s per unknown GID).
    """

    def __init__(self, node, topic: str, expected: str, recheck: float = 0.05):
        self.node = node
        self.topic = topic
        self.expected = expected
        self.recheck = recheck
        self.trusted: set = set()
        self.foreign: dict = {}              # gid → node name
        self.dropped = 0                     # messages from foreign publishers
        self._looked = {}                    # unknown gid → monotonic time of last look

    def verdict(self, gid: bytes):
        """True: the expected node's; False: another node's; None: not known yet."""
        import time
        if gid in self.trusted:
            return True
        if gid in self.foreign:
            self.dropped += 1
            return False
        now = time.monotonic()
        if now - self._looked.get(gid, -1e9) >= self.recheck:
            self._looked[gid] = now
            self._read_graph()
        if gid in self.trusted or gid in self.foreign:
            self._looked.pop(gid, None)
        if gid in self.foreign:
            self.dropped += 1
            return False
        return True if gid in self.trusted else None

    def _read_graph(self):
        for info in self.node.get_publishers_info_by_topic(self.topic):
            if info.node_name.startswith('_NODE_'):     # _NODE_NAME_UNKNOWN_: not named yet
                continue
            name = '/'.join(p for p in (info.node_namespace.strip('/'), info.node_name) if p)
            gid = bytes(info.endpoint_gid)[:_GID_SIZE]
            if '/' + name == self.expected:
                self.trusted.add(gid)
            elif gid not in self.foreign:
                self.foreign[gid] = '/' + name
                self.node.get_logger().error(
                    f'a second publisher on {self.topic}: {"/" + name} (only '
                    f'{self.expected} may publish there); its messages are dropped')

    def diagnostics_entry(self, owner: str):
        """(name, text, counts) for :func:`diagnostics_msg`, or None if no stranger."""
        if not self.foreign:
            return None
        return (f'{owner}: {self.topic}',
                f'foreign publishers {sorted(set(self.foreign.values()))}',
                {'foreign_publishers': len(self.foreign),
                 'dropped_foreign_publisher': self.dropped})


class GatedIntake:
    """A topic's messages through a :class:`PublisherGate`.

    Taken if their publisher is the expected node, dropped (counted as ``foreign_publisher``) if
    another node's, and held if the graph does not name the publisher yet (the newest ``keep``), to
    be decided by :meth:`release` once it does.
    """

    def __init__(self, gate: PublisherGate, drops: DropCounter, keep: int = 1):
        self.gate, self.drops, self.keep = gate, drops, keep
        self.held: list = []              # (gid, what, item)

    def offer(self, gid: bytes, what: str, item, take) -> None:
        """``take(item)`` if ``gid`` is trusted; ``what`` names the message in a drop."""
        verdict = self._vet(gid, what)
        if verdict is None:
            self.held = (self.held + [(gid, what, item)])[-self.keep:]
        elif verdict:
            take(item)

    def release(self, take) -> None:
        """Decide the held messages whose publishers the graph now names."""
        for held in list(self.held):
            gid, what, item = held
            verdict = self._vet(gid, what)
            if verdict is None:
                continue
            self.held.remove(held)
            if verdict:
                take(item)

    def _vet(self, gid, what):
        verdict = self.gate.verdict(gid)
        if verdict is False:
            gate = self.gate
            self.drops.drop('foreign_publisher', f'{what} on {gate.topic} from '
                                                 f'{gate.foreign[gid]}, not {gate.expected}')
        return verdict
