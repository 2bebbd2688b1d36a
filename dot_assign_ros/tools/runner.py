# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Start the node graph for a scenario, wait for its end, stop it cleanly.

:class:`GraphRun` is the Python API, modelled on nav2_simple_commander's
``BasicNavigator``: a small object whose verbs (:meth:`~GraphRun.start`,
:meth:`~GraphRun.wait`, :meth:`~GraphRun.stop`, :meth:`~GraphRun.run`) block and
return a result object; ``dot-assign run`` is its command line. Process supervision
(start, signal escalation, exit codes) is :class:`supervisor.ProcessSupervisor`'s.

Processes: one ``sim_node``, one ``assignment_node`` and the controllers split
over ``controller_processes`` processes (``controllers --agents …``), all in the
run's graph namespace. Every process gets the run's ``ROS_DOMAIN_ID`` and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; the runner itself listens in the same
domain and namespace for the plan, the events and the summary.

Faults: a controller process that dies, however it dies (``kill -9`` from another
shell, a crash, :meth:`GraphRun.kill_process`), is a loss the run survives: the sim
marks its agents lost after ``command_timeout`` and the run completes
(``GraphResult.died``). Any other process that dies before the summary fails the run.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field, replace
import math
import os
from pathlib import Path
import signal
import sys
import tempfile
import time

import yaml

from ..core.kinds import Executor, PlanBackend, Policy, RunStatus, Storage, Timing, values
from ..core.scenario_data import Scenario
from ..ros import _fastdds_shm
from ..ros import parameter_schema as schemas
from ..ros import topics
from ..ros.parameter_schema import ASSIGNMENT, CONTROLLER, MARKERS, RECORDER, SIM
from ..ros.supervisor import ProcessSupervisor

__all__ = ['RunStatus', 'GraphResult', 'GraphRun', 'ros_environment', 'separation_rows',
           'default_controller_processes', 'DISCOVERY_PORT']

DISCOVERY_PORT = 11811                    # Fast DDS's default discovery server port


def default_controller_processes(num_agents: int) -> int:
    """Controller processes for a 2-core machine (docs/BENCHMARKS.md).

    One up to 100 agents (the simulator and one controller process keep both cores busy; a second
    one gained nothing at 10v10 or 100v100), two above (unmeasured: it halves the time to create
    the nodes).
    """
    return 1 if num_agents <= 100 else 2


@dataclass
class GraphResult:
    """What a graph run produced.

    The sim's :class:`RunSummary` (None if it never came), the plans and events the runner heard,
    and every process's exit code.
    """

    status: RunStatus
    scenario: str
    policy: str
    summary: object = None            # core.run.RunSummary
    predicted_optimum: float = math.nan   # the sim's (its summary's): computed once, there
    plans: list = field(default_factory=list)
    events: list = field(default_factory=list)
    exit_codes: dict = field(default_factory=dict)
    died: dict = field(default_factory=dict)
    listener_dropped: dict = field(default_factory=dict)
    wall_time: float = 0.0
    log_dir: str = ''
    namespace: str = ''
    message: str = ''
    #: Nodes whose DDS teardown hung after their work had ended cleanly and whose exit
    #: watchdog ended it (exit 1 under faulthandler's header: not a failure; see FAULTS).
    teardown_ended: list = field(default_factory=list)

    def _get(self, name, default):
        return getattr(self.summary, name) if self.summary is not None else default

    @property
    def total_cost(self) -> float:
        return self._get('total_cost', math.nan)

    @property
    def remaining_cost(self) -> float:
        return self._get('remaining_cost', math.nan)

    @property
    def switches(self) -> int:
        return self._get('switches', -1)

    @property
    def agent_costs(self) -> list:
        return list(self._get('agent_costs', []))

    @property
    def final_assignment(self) -> dict:
        return dict(self._get('final_assignment', {}))

    @property
    def lost_agents(self) -> list:
        return list(self._get('lost_agents', []))

    @property
    def captures(self) -> list:
        return list(self._get('captures', []))

    def as_dict(self) -> dict:
        """JSON-ready: the summary's fields, then the run's status, exit codes and wall time.

        The summary's fields are as ``dot-assign reference --json`` prints them.
        """
        data = self.summary.as_dict() if self.summary is not None else {
            'scenario': self.scenario, 'policy': self.policy}
        data['predicted_optimum'] = self.predicted_optimum
        data.update({'status': str(self.status), 'exit_codes': dict(self.exit_codes),
                     'died': dict(self.died), 'listener_dropped': dict(self.listener_dropped),
                     'graph_wall_time': self.wall_time, 'log_dir': self.log_dir,
                     'namespace': self.namespace, 'message': self.message})
        return data

    def report(self) -> str:
        """A human summary table."""
        s = self.summary
        rows = [('status', str(self.status)), ('scenario', self.scenario),
                ('policy', self.policy)]
        if s is not None:
            rows += [
                ('agents × targets', f'{s.agents} × {s.targets}'),
                ('steps', f'{s.steps} ({s.duration:.3f} s sim time)'),
                ('total cost', f'{s.total_cost:.9g}'),
                ('predicted optimum', f'{self.predicted_optimum:.9g}'),
                ('cost-to-go left', f'{s.remaining_cost:.4g}'),
                ('total / optimum', f'{s.total_cost / self.predicted_optimum:.6f}'),
                ('switches', s.switches),
                ('plans', s.plans),
                ('captures', len(s.captures)),
                ('lost agents', ', '.join(f'agent_{i}' for i in s.lost_agents) or '-'),
                *separation_rows(s),
                ('assignment time', f'{1e3 * s.assignment_time:.2f} ms'),
                ('sim wall time', f'{s.wall_time:.2f} s'),
                ('real-time factor', f'{s.real_time_factor:.2f}×'),
                ('lockstep speed', f'{s.steps_per_second:.1f} steps/s'),
            ]
        rows += [('graph wall time', f'{self.wall_time:.2f} s'),
                 ('exit codes', ', '.join(f'{k}={v}' for k, v in self.exit_codes.items()))]
        if self.died:
            rows.append(('died mid-run', ', '.join(f'{k} (exit {v})'
                                                   for k, v in self.died.items())))
        if self.message:
            rows.append(('note', self.message))
        width = max(len(k) for k, _ in rows)
        return '\n'.join(f'{k:<{width}}  {v}' for k, v in rows)


def separation_rows(summary) -> list:
    """The report's rows on separation (issue 22) of a :class:`core.run.RunSummary`.

    The closest approach (m) always; with a safety radius, the violations of it; with the
    safety filter at work, the commands it changed and its infeasible QPs.
    """
    s = summary
    text = f'{s.min_separation:.6g} m'
    if s.safety_radius > 0:
        text += (f', {s.separation_violations} violation'
                 f'{"" if s.separation_violations == 1 else "s"} of safety_radius '
                 f'{s.safety_radius:g} m')
    rows = [('min separation', text)]
    if s.filtered_commands or s.infeasible_commands:
        rows.append(('safety filter', f'{s.filtered_commands} commands filtered, '
                                      f'{s.infeasible_commands} infeasible'))
    return rows


def ros_environment(domain_id: int) -> dict:
    """The environment every process of a run gets.

    The run's domain and, unless the caller chose otherwise, localhost-only discovery.
    """
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _ros_params(params: dict, schema) -> list:
    """``-p name:=value`` arguments for each of ``params``, in order.

    Each must be a parameter of the node's ``schema`` (:mod:`ros.parameter_schema`), and
    one of its choices if it has them: ValueError naming it otherwise (a node would
    ignore an unknown name).
    """
    for name, value in params.items():
        try:
            parameter = schemas.entry(schema, name)
        except KeyError:
            if name != 'use_sim_time':            # every node's, from rclpy
                raise ValueError(f'{name} is not a parameter of this node '
                                 f'({", ".join(p.name for p in schema)})') from None
            continue
        if parameter.choices:
            parameter.check(str(value))

    def text(value) -> str:
        return str(value).lower() if isinstance(value, bool) else str(value)
    return [arg for name, value in params.items() for arg in ('-p', f'{name}:={text(value)}')]


class GraphRun:
    """One run of the graph.

    Parameters
    ----------
    scenario : Scenario
    policy : {'dyn', 'emd'}
    domain_id : int, optional
        ROS_DOMAIN_ID for every process (default: the environment's, else 0).
    namespace : str
        The graph's namespace ('' for the root): every topic of the run is under it.
    controller_processes : int, optional
        Processes the controllers are split over (default:
        :func:`default_controller_processes`).
    real_time : bool
        Pace the simulator to the wall clock instead of lockstep-as-fast-as-possible.
    timing : {'lockstep', 'live'}
        ``live``: every node runs on the clock, nobody waits for anyone (sim_node's live
        mode; ``sim_parameters`` set its state rate, latency, drops).
    markers : bool
        Also start ``markers_node`` (a MarkerArray on ``markers`` for RViz/Foxglove).
    sim_parameters : dict, optional
        Further ``-p name:=value`` parameters of the sim.
    controller_parameters : dict, optional
        Further parameters of every controller process (the safety filter's gains, say).
    command_delay : float, optional
        Live: the ``command_delay`` (s) of the controllers and of the assignment node,
        both (default: theirs, one control period).
    bag : str or Path, optional
        Record every topic into this rosbag2 directory (a recorder process).
    bag_storage : {'mcap', 'sqlite3'}
    backend : {'pot', 'scipy', 'sparse', 'auto'}
    executor : {'events', 'single'}
        Executor of the controller processes.
    command_timeout : float
        Wall seconds before a missing command marks its agent lost.
    log_dir : str or Path, optional
        Where each process's output goes (default: a fresh temporary directory).
    extra_processes : list of (name, argv) to start with the graph (tests use it).
    ready_names : list of str
        Further names the sim waits for on ``sim/ready`` before its first step (besides
        the runner's listener and the recorder): a test's observer that must hear every
        message of the run reports ready once its subscriptions have matched.
    deferred : list of str
        Process names :meth:`start` leaves out, for :meth:`start_process` later
        (a late-joining controller, say).
    hosts : dict of str to list of str, optional
        Spread the graph over virtual hosts (:mod:`virtual_hosts`: network namespaces on
        one switch, made for the run and removed after it): host name → the processes it
        runs, by name (``sim``, ``assignment``, ``controllers_0`` …) or ``controllers``
        for every controller process. Processes not named (recorder, markers) run on the
        sim's host, and so does the runner's listener. DDS then goes over UDPv4 on the
        subnet (:data:`virtual_hosts.HOST_ENVIRONMENT`). The listener must be the first DDS
        participant of this process (Fast DDS keeps process-wide state from the first).
    discovery_server : bool
        With ``hosts``: discover through a Fast DDS discovery server
        (``fast-discovery-server``, a process ``discovery`` on the sim's host, port
        :data:`DISCOVERY_PORT`) instead of multicast: every process gets
        ``ROS_DISCOVERY_SERVER``. Not with ``bag`` (the
        recorder discovers every topic, which needs a super client).
    """

    def __init__(self, scenario: Scenario, policy: str = Policy.DYN,
                 domain_id: int | None = None, controller_processes: int | None = None,
                 real_time: bool = False, bag=None, bag_storage: str = Storage.MCAP,
                 backend: str = PlanBackend.AUTO, executor: str = Executor.EVENTS,
                 command_timeout: float = 5.0, log_dir=None, extra_processes=None,
                 deferred=None, namespace: str = '', timing: str = Timing.LOCKSTEP,
                 markers: bool = False, sim_parameters: dict | None = None,
                 hosts: dict | None = None, discovery_server: bool = False,
                 command_delay: float | None = None, ready_names=(),
                 controller_parameters: dict | None = None):
        for schema, name, value in ((ASSIGNMENT, 'policy', policy),
                                    (ASSIGNMENT, 'backend', backend), (SIM, 'timing', timing)):
            schemas.check(schema, name, value)        # the node parameters they set
        for name, value, kind in (('executor', executor, Executor),
                                  ('bag_storage', bag_storage, Storage)):
            if value not in values(kind):
                raise ValueError(f'{name} must be one of {values(kind)}, got {value!r}')
        if domain_id is None:
            domain_id = int(os.environ.get('ROS_DOMAIN_ID', '0'))
        if not 0 <= domain_id <= 232:
            raise ValueError(f'domain_id must be in 0..232, got {domain_id}')
        if controller_processes is None:
            controller_processes = default_controller_processes(scenario.num_agents)
        if controller_processes < 1:
            raise ValueError(f'controller_processes must be ≥ 1, got {controller_processes}')
        if not 0 < command_timeout < float('inf'):
            raise ValueError(f'command_timeout must be a finite number > 0 s, got '
                             f'{command_timeout}')
        self.namespace = _check_namespace(namespace)
        self.scenario = scenario
        self.policy = Policy(policy)
        self.domain_id = domain_id
        self.controller_processes = min(controller_processes, scenario.num_agents)
        self.real_time = real_time
        self.timing = Timing(timing)
        self.markers = bool(markers)
        self.sim_parameters = dict(sim_parameters or {})
        self.controller_parameters = dict(controller_parameters or {})
        for name, value in self.controller_parameters.items():
            schemas.check(CONTROLLER, name, value)
        if command_delay is not None:
            if self.timing != Timing.LIVE:
                raise ValueError('command_delay is an option of live timing (timing=live)')
            if not 0 <= command_delay < float('inf'):
                raise ValueError(f'command_delay must be a finite number >= 0 s, got '
                                 f'{command_delay}')
        self.command_delay = command_delay
        self.bag = None if bag is None else Path(bag)
        self.bag_storage = Storage(bag_storage)
        self.backend = PlanBackend(backend)
        self.executor = Executor(executor)
        self.command_timeout = command_timeout
        self.log_dir = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix='dot-assign-'))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.extra_processes = list(extra_processes or [])
        self.deferred = set(deferred or [])
        self.ready_names = [str(name) for name in ready_names]
        self.hosts = _check_hosts(hosts)
        self.network = None               # the VirtualHosts of a run across hosts
        self.discovery_server = bool(discovery_server)
        if self.discovery_server and not self.hosts:
            raise ValueError('discovery_server is an option of a run across hosts (hosts=...)')
        if self.discovery_server and self.bag is not None:
            raise ValueError('discovery_server: the recorder needs simple discovery (it '
                             'discovers every topic); record without discovery_server')
        env = ros_environment(domain_id)
        if self.hosts:
            from ..ros.virtual_hosts import HOST_ENVIRONMENT
            env.update(HOST_ENVIRONMENT)
        # A dead controller process is a loss the run survives (the sim marks its agents
        # lost after command_timeout); any other process that dies fails the run.
        self.supervisor = ProcessSupervisor(
            env, self.log_dir, first_to_stop='recorder',
            survivable=lambda name: name.startswith('controllers_'))
        self._env = self.supervisor.env       # what every process of the run gets
        self._listener_locks: set = set()
        self._failure = ''
        self._listener = None
        self._started = None
        if self.hosts:
            self.placement()              # a bad placement fails here, before any host exists

    # The supervisor's state, under the names tests and scripts use.
    @property
    def processes(self) -> dict:
        return self.supervisor.processes

    @property
    def restarted(self) -> dict:
        return self.supervisor.restarted

    @property
    def killed(self) -> set:
        return self.supervisor.killed

    @property
    def interrupts(self) -> int:
        return self.supervisor.interrupts

    @property
    def died(self) -> dict:
        return self.supervisor.died

    @property
    def shm_removed(self) -> list:
        return self.supervisor.shm_removed

    # ---------------------------------------------------------------- process set
    def _params_file(self) -> Path:
        path = self.log_dir / 'scenario.yaml'
        self.scenario.to_yaml(path)
        params = self.log_dir / 'params.yaml'
        params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
            'scenario': str(path)}}}))
        return params

    def _ready_names(self) -> str:
        names = (['runner'] + (['recorder'] if self.bag is not None else [])
                 + self.ready_names)
        return '[' + ', '.join(names) + ']'

    def commands(self) -> dict:
        """The argv of every process of the run, by name."""
        params = str(self._params_file())
        py = [sys.executable, '-m']
        ros = ['--ros-args', '--params-file', params]
        if self.namespace:
            # Nodes on sim time take the graph's clock; '/clock' is what rclpy subscribes.
            ros += ['-r', f'__ns:={self.namespace}',
                    '-r', f'/clock:={topics.CLOCK.resolve(self.namespace)}']
        # Live: every node keeps the wall clock (the sim's states are stamped on it).
        sim_time = {} if self.timing == Timing.LIVE else {'use_sim_time': 'true'}
        timing, stay = {'timing': self.timing}, {'exit_when_done': 'false'}
        tasking = dict(timing)                    # the assignment's and the controllers'
        if self.command_delay is not None:
            tasking['command_delay'] = float(self.command_delay)

        def node(module, *args, params, schema, ros=ros):
            return (py + [f'dot_assign_ros.{module}', *args] + ros
                    + _ros_params(params, schema))
        commands = {
            'sim': node('sim_node', params={
                **timing, 'wait_for': self._ready_names(), **stay,
                'real_time': str(self.real_time).lower(),
                'command_timeout': float(self.command_timeout), **self.sim_parameters},
                schema=SIM),
            'assignment': node('nodes.assignment_node', params={
                **sim_time, **tasking, 'policy': self.policy, 'backend': self.backend, **stay},
                schema=ASSIGNMENT),
        }
        n, k = self.scenario.num_agents, self.controller_processes
        for p in range(k):
            commands[f'controllers_{p}'] = node(
                'nodes.controller_node', '--agents', *[str(i) for i in range(p, n, k)],
                '--executor', self.executor, '--namespace', self.namespace,
                ros=['--ros-args', '--params-file', params],
                params={**stay, **tasking, **self.controller_parameters}, schema=CONTROLLER)
        if self.markers:
            commands['markers'] = node('nodes.markers_node', params=stay, schema=MARKERS)
        if self.bag is not None:
            commands['recorder'] = node('nodes.recorder_node', str(self.bag), '--storage',
                                        self.bag_storage, params=sim_time, schema=RECORDER)
        for name, argv in self.extra_processes:
            commands[name] = list(argv)
        if self.discovery_server:
            commands['discovery'] = [_discovery_server_program(), '-i', '0', '-l',
                                     self._discovery_address(), '-p', str(DISCOVERY_PORT)]
        if self.network is not None:
            placement = self.placement(commands)
            commands = {name: self.network.command(placement[name], argv)
                        for name, argv in commands.items()}
        return commands

    def _discovery_address(self) -> str:
        """Where the discovery server listens: the sim's host's address, or loopback."""
        if self.network is None:
            return '127.0.0.1'
        return self.network.addresses[self._sim_host()].split('/')[0]

    def _sim_host(self) -> str:
        return next((h for h, entries in self.hosts.items() if 'sim' in entries),
                    next(iter(self.hosts)))

    def placement(self, commands=None) -> dict:
        """The host of every process (a run across hosts): process name → host."""
        names = list(commands or self.commands())
        placed = {}
        for host, entries in self.hosts.items():
            for entry in entries:
                matched = [n for n in names if n == entry or (
                    entry == 'controllers' and n.startswith('controllers_'))]
                if not matched:
                    raise ValueError(f'hosts: {host} names {entry!r}, which is no process of '
                                     f'this run ({", ".join(names)})')
                for name in matched:
                    if name in placed:
                        raise ValueError(f'hosts: {name} is placed on both {placed[name]} '
                                         f'and {host}')
                    placed[name] = host
        home = self._sim_host()
        return {name: placed.get(name, home) for name in names}

    # ----------------------------------------------------------------- the verbs
    def start(self):
        """Start the listener and every process (the recorder first, the sim last)."""
        from ..ros._listener import RunListener
        self._started = time.monotonic()
        # The listener in this process must discover like the graph's processes do.
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        held = _fastdds_shm.owned_lock_files(os.getpid())
        if self.hosts:
            from ..ros.virtual_hosts import VirtualHosts
            self.network = VirtualHosts(list(self.hosts))
        self.supervisor.commands = self.commands()
        if self.discovery_server:
            self.supervisor.env['ROS_DISCOVERY_SERVER'] = \
                f'{self._discovery_address()}:{DISCOVERY_PORT}'
            self.supervisor.start('discovery')
        if self.network is not None:
            with self.network.entered(self._sim_host()), \
                    _environment(self.supervisor.env):
                self._listener = RunListener(self.domain_id, self.namespace,
                                             self._filtering())
        else:
            self._listener = RunListener(self.domain_id, self.namespace, self._filtering())
        self._listener_locks = _fastdds_shm.owned_lock_files(os.getpid()) - held
        unknown = self.deferred - set(self.supervisor.commands)
        if unknown:
            raise ValueError(f'deferred names unknown processes {sorted(unknown)}')
        order = sorted(self.supervisor.commands, key=lambda n: (n != 'recorder', n == 'sim'))
        for name in order:
            if name not in self.deferred and name not in self.supervisor.processes:
                self.supervisor.start(name)
        return self

    def start_process(self, name: str):
        """Start (or restart, once it has exited) one process of the run by name."""
        return self.supervisor.start(name)

    def kill_process(self, name: str, sig=signal.SIGKILL, timeout: float = 10.0) -> int:
        """Send ``sig`` to one process and wait for it to end; returns its exit code.

        The run is meant to survive it: its exit code does not fail the run.
        """
        return self.supervisor.kill(name, sig, timeout)

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the summary arrives (True) or a process dies / time runs out."""
        if timeout is None:
            sc = self.scenario
            timeout = 120.0 + 2.0 * sc.num_steps * max(1, sc.num_agents / 10)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self._listener.summary_event.wait(0.1):
                return True
            failure = self.supervisor.watch()
            if failure:
                self._failure = failure
                return False
        self._failure = f'no summary within {timeout:.0f} s'
        return False

    def stop(self, grace: float = 10.0) -> dict:
        """Stop every process (the recorder first and alone); return the exit codes."""
        codes = self.supervisor.stop(grace)
        if self._listener is not None:
            self._listener.close()
            self.supervisor.shm_removed += _fastdds_shm.remove_stale(self._listener_locks)
            self._listener_locks = set()
        if self.network is not None:
            self.network.close()
        return codes

    def run(self, timeout: float | None = None) -> GraphResult:
        """Start, wait for the end, stop; the result says how it went."""
        self._failure = ''
        status = RunStatus.FAILED
        try:
            self.start()
            finished = self.wait(timeout)
            status = RunStatus.SUCCEEDED if finished else RunStatus.FAILED
            if finished and self._filtering():
                # The filter's counts are the controllers' (/diagnostics, once a second).
                deadline = time.monotonic() + 5.0
                while (self._listener.final_filter_counts(self.scenario.num_agents) is None
                       and time.monotonic() < deadline):
                    time.sleep(0.05)
        except KeyboardInterrupt:
            status, self._failure = RunStatus.CANCELED, 'interrupted'
            self.supervisor.interrupts += 1
        finally:
            codes = self.stop()
        if self.interrupts and status != RunStatus.SUCCEEDED:
            status, self._failure = RunStatus.CANCELED, 'interrupted'
        return self.result(status, codes)

    def result(self, status: RunStatus, codes: dict, optimum: float = math.nan) -> GraphResult:
        """The result of a run driven with :meth:`start`, :meth:`wait` and :meth:`stop`.

        ``codes`` is what :meth:`stop` returned; :meth:`run` returns it too. The predicted
        optimum is the sim's, as its summary reports it (``optimum`` if there is none).
        """
        listener = self._listener
        message = self._failure
        failed = self.supervisor.failed(codes)
        if status == RunStatus.SUCCEEDED and failed:
            status, message = RunStatus.FAILED, f'non-zero exit codes {failed}'
            for name in sorted(self.supervisor.stuck | (self.supervisor.teardown_stuck
                                                        & set(failed))):
                message += (f'; {name} did not exit when asked, its stacks:\n'
                            f'{self.supervisor.log_tail(name, 80)}')
        if status == RunStatus.SUCCEEDED and self.died:
            message = '; '.join(f'{n} died mid-run (exit {c}): its agents were lost'
                                for n, c in self.died.items())
        stuck = sorted(self.supervisor.teardown_stuck)
        if stuck:
            note = (f"{', '.join(stuck)}: DDS teardown stuck after the run, ended by the "
                    "node's exit watchdog (every thread's stack is in its log)")
            message = f'{message}; {note}' if message else note
        summary = listener.summary if listener else None
        counts = (listener.final_filter_counts(self.scenario.num_agents)
                  if listener and summary is not None and self._filtering() else None)
        if counts is not None:
            summary = replace(summary, filtered_commands=counts[0],
                              infeasible_commands=counts[1])
        if math.isnan(optimum) and summary is not None:
            optimum = summary.predicted_optimum
        return GraphResult(
            status=status, scenario=self.scenario.name, policy=str(self.policy),
            summary=summary, predicted_optimum=optimum,
            plans=listener.adopted_plans() if listener else [],
            events=list(listener.events) if listener else [], exit_codes=codes,
            died=dict(self.died),
            listener_dropped=dict(listener.dropped) if listener else {},
            wall_time=time.monotonic() - (self._started or time.monotonic()),
            log_dir=str(self.log_dir), namespace=self.namespace, message=message,
            teardown_ended=[name for name in stuck if name not in failed])

    def log_tail(self, name: str, lines: int = 30) -> str:
        return self.supervisor.log_tail(name, lines)

    def _filtering(self) -> bool:
        """Whether the controllers filter their commands (core.safety)."""
        return (self.scenario.safety_radius > 0
                and self.controller_parameters.get('safety_filter', True))


def _discovery_server_program() -> str:
    """Fast DDS's ``fast-discovery-server`` (what ``fastdds discovery`` runs).

    The one installed beside this Python (the ROS wheels put it there), else on PATH.
    """
    import shutil
    beside = Path(sys.executable).with_name('fast-discovery-server')
    return str(beside) if beside.exists() else (shutil.which('fast-discovery-server')
                                                or 'fast-discovery-server')


def _check_hosts(hosts) -> dict:
    """``{host: [process, …]}`` as given (lists of names), or {} for one host."""
    if not hosts:
        return {}
    checked = {}
    for host, entries in dict(hosts).items():
        entries = [entries] if isinstance(entries, str) else list(entries)
        if not entries or not all(isinstance(e, str) and e for e in entries):
            raise ValueError(f'hosts: {host!r} must name at least one process, got {entries!r}')
        checked[str(host)] = entries
    return checked


@contextlib.contextmanager
def _environment(env: dict):
    """``os.environ`` as ``env`` for the body (a participant made in it reads it)."""
    saved = dict(os.environ)
    os.environ.clear()
    os.environ.update(env)
    try:
        yield
    finally:
        os.environ.clear()
        os.environ.update(saved)


def _check_namespace(namespace: str) -> str:
    """'/a/b' (or '' for the root) from 'a/b', '/a/b' or '/'.

    ValueError if not a valid ROS namespace.
    """
    import re
    text = str(namespace or '').strip('/')
    if not text:
        return ''
    for token in text.split('/'):
        if not re.fullmatch(r'[A-Za-z][A-Za-z0-9_]*', token) or '__' in token:
            raise ValueError(f'namespace {namespace!r}: {token!r} is not a ROS name token '
                             '(a letter, then letters, digits and single underscores)')
    return '/' + text
