"""Start the node graph for a scenario, wait for its end, stop it cleanly.

:class:`GraphRun` is the Python API (modelled on nav2_simple_commander's
``BasicNavigator``: a small object with blocking calls that returns a result
object); ``dot-assign run`` is its command line.

Processes: one ``sim_node``, one ``assignment_node`` and the controllers
split over ``controller_processes`` processes (``controllers --agents …``).
Every process gets the run's ``ROS_DOMAIN_ID`` and
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; the runner itself listens on the
same domain for the plan, the events and the summary.
"""

from __future__ import annotations

import enum
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .core.scenario import Scenario

__all__ = ['RunStatus', 'GraphResult', 'GraphRun', 'predicted_optimum', 'ros_environment']



def default_controller_processes(num_agents: int) -> int:
    """Controller processes for a 2-core machine (README, *Benchmarks*): one up to 100
    agents (the simulator and one controller process keep both cores busy; a second one
    gained nothing at 10v10 or 100v100), two above (unmeasured: it halves the time to
    create the nodes)."""
    return 1 if num_agents <= 100 else 2


class RunStatus(enum.Enum):
    SUCCEEDED = 'succeeded'       # the sim finished and every process exited 0
    FAILED = 'failed'             # a process failed or the summary never came
    CANCELED = 'canceled'         # stopped by the user (SIGINT) before the end


@dataclass
class GraphResult:
    """What a graph run produced (the summary comes from ``/sim/summary``)."""

    status: RunStatus
    scenario: str
    policy: str
    summary: dict = field(default_factory=dict)
    predicted_optimum: float = float('nan')
    plans: list = field(default_factory=list)
    events: list = field(default_factory=list)
    exit_codes: dict = field(default_factory=dict)
    wall_time: float = 0.0
    log_dir: str = ''
    message: str = ''

    @property
    def total_cost(self) -> float:
        return float(self.summary.get('total_cost', 'nan'))

    @property
    def remaining_cost(self) -> float:
        return float(self.summary.get('remaining_cost', 'nan'))

    @property
    def switches(self) -> int:
        return int(self.summary.get('switches', -1))

    @property
    def agent_costs(self) -> list:
        return list(self.summary.get('agent_costs', []))

    @property
    def final_assignment(self) -> dict:
        text = self.summary.get('final_assignment', '')
        return {int(a): int(t) for a, t in (p.split(':') for p in text.split(',') if p)}

    @property
    def lost_agents(self) -> list:
        return [n for n in self.summary.get('lost_agents', '').split(',') if n]

    @property
    def captures(self) -> int:
        return int(self.summary.get('captures', 0))

    def as_dict(self) -> dict:
        return {'status': self.status.value, 'scenario': self.scenario, 'policy': self.policy,
                'predicted_optimum': self.predicted_optimum, 'summary': self.summary,
                'exit_codes': self.exit_codes, 'wall_time': self.wall_time,
                'plans': len(self.plans), 'message': self.message}

    def report(self) -> str:
        """A human summary table."""
        s = self.summary
        rows = [('status', self.status.value), ('scenario', self.scenario),
                ('policy', self.policy)]
        if s:
            total = self.total_cost
            rows += [
                ('agents × targets', f'{s.get("agents")} × {s.get("targets")}'),
                ('steps', f'{s.get("steps")} ({float(s.get("sim_time", 0)):.3f} s sim time)'),
                ('total cost', f'{total:.9g}'),
                ('predicted optimum', f'{self.predicted_optimum:.9g}'),
                ('cost-to-go left', f'{self.remaining_cost:.4g}'),
                ('total / optimum', f'{total / self.predicted_optimum:.6f}'),
                ('switches', s.get('switches')),
                ('plans', s.get('plans')),
                ('captures', s.get('captures')),
                ('lost agents', s.get('lost_agents') or '-'),
                ('assignment time', f'{1e3 * float(s.get("assignment_time", 0)):.2f} ms'),
                ('sim wall time', f'{float(s.get("wall_time", 0)):.2f} s'),
                ('real-time factor', f'{float(s.get("real_time_factor", 0)):.2f}×'),
                ('lockstep speed', f'{float(s.get("steps_per_second", 0)):.1f} steps/s'),
            ]
        rows += [('graph wall time', f'{self.wall_time:.2f} s'),
                 ('exit codes', ', '.join(f'{k}={v}' for k, v in self.exit_codes.items()))]
        if self.message:
            rows.append(('note', self.message))
        width = max(len(k) for k, _ in rows)
        return '\n'.join(f'{k:<{width}}  {v}' for k, v in rows)


def predicted_optimum(scenario: Scenario, backend: str = 'auto') -> float:
    """Σ C[i, σ(i)] of the optimal digital-LQT plan at t = 0 (core, no ROS)."""
    # Imported here: the solvers (POT, python-control) take seconds to import, and a
    # GraphRun that refuses its arguments should say so at once.
    from .core.planning import Pricing, make_plan
    from .core.world import World
    pricing = Pricing(scenario.models, 'digital', scenario.control_period)
    world = World(scenario, pricing)
    world.apply_due_events()
    return make_plan(pricing, 'dyn', 0.0, backend=backend, **world.plan_inputs()).predicted_cost


def ros_environment(domain_id: int) -> dict:
    """The environment every process of a run gets: the run's domain and, unless the
    caller chose otherwise, localhost-only discovery."""
    env = dict(os.environ)
    env['ROS_DOMAIN_ID'] = str(domain_id)
    env.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    return env


class GraphRun:
    """One run of the graph.

    Parameters
    ----------
    scenario : Scenario
    policy : {'dyn', 'emd'}
    domain_id : int, optional
        ROS_DOMAIN_ID for every process (default: the environment's, else 0).
    controller_processes : int, optional
        Processes the controllers are split over (default:
        :func:`default_controller_processes`).
    real_time : bool
        Pace the simulator to the wall clock instead of lockstep-as-fast-as-possible.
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
    deferred : list of str
        Process names :meth:`start` leaves out, for :meth:`start_process` later
        (a late-joining controller, say).
    """

    def __init__(self, scenario: Scenario, policy: str = 'dyn', domain_id: int | None = None,
                 controller_processes: int | None = None,
                 real_time: bool = False, bag=None, bag_storage: str = 'mcap',
                 backend: str = 'auto', executor: str = 'events',
                 command_timeout: float = 5.0, log_dir=None, extra_processes=None,
                 deferred=None):
        if policy not in ('dyn', 'emd'):
            raise ValueError(f'policy must be dyn or emd, got {policy!r}')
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
        self.scenario = scenario
        self.policy = policy
        self.domain_id = domain_id
        self.controller_processes = min(controller_processes, scenario.num_agents)
        self.real_time = real_time
        self.bag = None if bag is None else Path(bag)
        self.bag_storage = bag_storage
        self.backend = backend
        self.executor = executor
        self.command_timeout = command_timeout
        self.log_dir = Path(log_dir) if log_dir else Path(tempfile.mkdtemp(prefix='dot-assign-'))
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.extra_processes = list(extra_processes or [])
        self.deferred = set(deferred or [])
        self.processes: dict = {}
        self._commands: dict = {}
        self._env: dict = {}
        self.restarted: dict = {}
        self.killed: set = set()
        self._failure = ''
        self._stopped = None
        self._stopping = False
        self._spawn_active = False        # a helper thread is in Popen (start_process)
        self.interrupts = 0               # KeyboardInterrupts the run has had
        self._logs = []
        self._listener = None
        self._started = None

    # ---------------------------------------------------------------- process set
    def _params_file(self) -> Path:
        path = self.log_dir / 'scenario.yaml'
        self.scenario.to_yaml(path)
        params = self.log_dir / 'params.yaml'
        params.write_text(yaml.safe_dump({'/**': {'ros__parameters': {
            'scenario': str(path)}}}))
        return params

    def _ready_names(self) -> str:
        names = ['runner'] + (['recorder'] if self.bag is not None else [])
        return '[' + ', '.join(names) + ']'

    def commands(self) -> dict:
        """The argv of every process of the run, by name."""
        params = str(self._params_file())
        py = [sys.executable, '-m']
        ros = ['--ros-args', '--params-file', params]
        sim_time = ['-p', 'use_sim_time:=true']
        commands = {
            'sim': py + ['dot_assign_ros.sim_node'] + ros + [
                '-p', f'wait_for:={self._ready_names()}', '-p', 'exit_when_done:=false',
                '-p', f'real_time:={str(self.real_time).lower()}',
                '-p', f'command_timeout:={float(self.command_timeout)}'],
            'assignment': py + ['dot_assign_ros.assignment_node'] + ros + sim_time + [
                '-p', f'policy:={self.policy}', '-p', f'backend:={self.backend}'],
        }
        n, k = self.scenario.num_agents, self.controller_processes
        for p in range(k):
            agents = [str(i) for i in range(p, n, k)]
            commands[f'controllers_{p}'] = py + [
                'dot_assign_ros.controller_node', '--agents', *agents,
                '--executor', self.executor] + ros
        if self.bag is not None:
            commands['recorder'] = py + ['dot_assign_ros.recorder_node', str(self.bag),
                                         '--storage', self.bag_storage] + ros + sim_time
        for name, argv in self.extra_processes:
            commands[name] = list(argv)
        return commands

    def start(self):
        """Start the listener and every process."""
        from ._listener import RunListener
        self._started = time.monotonic()
        # The listener in this process must discover like the graph's processes do.
        os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
        self._listener = RunListener(self.domain_id)
        self._env = ros_environment(self.domain_id)
        self._commands = self.commands()
        unknown = self.deferred - set(self._commands)
        if unknown:
            raise ValueError(f'deferred names unknown processes {sorted(unknown)}')
        # The recorder first, so it sees the first messages; the sim last.
        order = sorted(self._commands, key=lambda n: (n != 'recorder', n == 'sim'))
        for name in order:
            if name not in self.deferred:
                self.start_process(name)
        return self

    def start_process(self, name: str):
        """Start (or restart, once it has exited) one process of the run by name."""
        previous = self.processes.get(name)
        if previous is not None and previous.poll() is None:
            raise RuntimeError(f'process {name!r} is still running')
        log = open(self.log_dir / f'{name}.log', 'a')
        self._logs.append(log)
        if previous is not None:
            self.restarted.setdefault(name, []).append(previous.returncode)
        self.killed.discard(name)
        failed = []

        def spawn():
            # Flag first, then look: stop() sets _stopping first, then looks at the flag,
            # so either this spawn sees the stop or the stop waits for this spawn.
            self._spawn_active = True
            try:
                if not self._stopping:
                    self.processes[name] = subprocess.Popen(
                        self._commands[name], env=self._env, stdout=log,
                        stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                        start_new_session=True)
            except OSError as err:
                failed.append(err)
            finally:
                self._spawn_active = False
        # Popen runs in a helper thread: a KeyboardInterrupt (raised in the main thread
        # only) could otherwise land after the fork and before the child is recorded,
        # and stop() would never know of it.
        thread = threading.Thread(target=spawn, name=f'spawn {name}', daemon=True)
        thread.start()
        thread.join()
        if failed:
            raise failed[0]
        return self.processes[name]

    def kill_process(self, name: str, sig=signal.SIGKILL, timeout: float = 10.0) -> int:
        """Send ``sig`` to one process and wait for it to end; returns its exit code."""
        proc = self.processes[name]
        self.killed.add(name)
        _signal(proc, sig)
        code = proc.wait(timeout)
        if sig == signal.SIGKILL:
            _clean_shared_memory()
        return code

    def wait(self, timeout: float | None = None) -> bool:
        """Block until the summary arrives (True) or a process dies / time runs out."""
        if timeout is None:
            timeout = 120.0 + 2.0 * self.scenario.num_steps * max(1, self.scenario.num_agents
                                                                    / 10)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if self._listener.summary_event.wait(0.1):
                return True
            # A process stopped with kill_process is a fault the run is meant to survive.
            dead = {n: p.returncode for n, p in self.processes.items()
                    if n not in self.killed and p.poll() is not None and p.returncode != 0}
            if dead:
                self._failure = f'process exited early: {dead}'
                return False
        self._failure = f'no summary within {timeout:.0f} s'
        return False

    def stop(self, grace: float = 10.0) -> dict:
        """SIGINT every process, escalate to SIGTERM then SIGKILL; return exit codes.

        The recorder goes first, and alone: it drains what the graph has published
        before anything it records from stops. Calling it again (a ``finally`` after
        :meth:`run`) only returns the codes.
        """
        if self._stopped is not None:
            return dict(self._stopped)
        self._stopping = True
        while self._spawn_active:         # a start_process that an interrupt cut short
            try:
                time.sleep(0.01)
            except KeyboardInterrupt:
                self.interrupts += 1
        recorder = self.processes.get('recorder')
        if recorder is not None and recorder.poll() is None:
            try:
                _signal(recorder, signal.SIGINT)
                recorder.wait(grace)
            except subprocess.TimeoutExpired:
                pass
            except KeyboardInterrupt:
                self.interrupts += 1
        killed = False
        procs = list(self.processes.values())
        # Interrupts while stopping (the one that cancelled the run arriving as the run
        # ends, or Ctrl-C pressed again) must not leave processes behind: the first lets
        # the graceful stop go on; the next skips to SIGKILL.
        phases = ((signal.SIGINT, grace), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0))
        phase, sent, deadline = 0, -1, 0.0
        while phase < len(phases) and any(p.poll() is None for p in procs):
            sig, wait_s = phases[phase]
            try:
                if sent < phase:
                    sent, deadline = phase, time.monotonic() + wait_s
                    for proc in procs:
                        if proc.poll() is None and not (sig == signal.SIGINT
                                                        and proc is recorder):
                            _signal(proc, sig)
                            killed = killed or sig == signal.SIGKILL
                for proc in procs:
                    try:
                        proc.wait(max(0.0, deadline - time.monotonic()))
                    except subprocess.TimeoutExpired:
                        pass
                phase += 1
            except KeyboardInterrupt:
                self.interrupts += 1
                if self.interrupts > 1:
                    phase = len(phases) - 1
        for proc in self.processes.values():
            if proc.poll() is None:           # interrupted while sending SIGKILL
                _signal(proc, signal.SIGKILL)
                killed = True
                proc.wait()
        if killed:
            _clean_shared_memory()
        if self._listener is not None:
            self._listener.close()
        for log in self._logs:
            log.close()
        self._stopped = {name: proc.returncode for name, proc in self.processes.items()}
        return dict(self._stopped)

    def run(self, timeout: float | None = None) -> GraphResult:
        """Start, wait for the end, stop; the result says how it went."""
        self._failure = ''
        status = RunStatus.FAILED
        try:
            optimum = predicted_optimum(self.scenario, self.backend)
            self.start()
            finished = self.wait(timeout)
            status = RunStatus.SUCCEEDED if finished else RunStatus.FAILED
        except KeyboardInterrupt:
            status, self._failure = RunStatus.CANCELED, 'interrupted'
            self.interrupts += 1
            optimum = float('nan')
        finally:
            codes = self.stop()
        if self.interrupts and status != RunStatus.SUCCEEDED:
            status, self._failure = RunStatus.CANCELED, 'interrupted'
        return self.result(status, codes, optimum)

    def result(self, status: RunStatus, codes: dict,
               optimum: float = float('nan')) -> GraphResult:
        """The result of a run driven with :meth:`start`, :meth:`wait` and :meth:`stop`
        (``codes`` is what :meth:`stop` returned); :meth:`run` returns it too."""
        listener = self._listener
        message = self._failure
        # Processes stopped with kill_process are faults the run was meant to survive.
        if status == RunStatus.SUCCEEDED and any(c != 0 for n, c in codes.items()
                                                 if n not in self.killed):
            status, message = RunStatus.FAILED, f'non-zero exit codes {codes}'
        return GraphResult(
            status=status, scenario=self.scenario.name, policy=self.policy,
            summary=listener.summary if listener else {}, predicted_optimum=optimum,
            plans=list(listener.plans) if listener else [],
            events=list(listener.events) if listener else [], exit_codes=codes,
            wall_time=time.monotonic() - (self._started or time.monotonic()),
            log_dir=str(self.log_dir), message=message)

    def log_tail(self, name: str, lines: int = 30) -> str:
        path = self.log_dir / f'{name}.log'
        if not path.exists():
            return ''
        return '\n'.join(path.read_text(errors='replace').splitlines()[-lines:])


def _signal(proc, sig):
    try:
        os.killpg(proc.pid, sig)
    except (ProcessLookupError, PermissionError):
        pass


def _clean_shared_memory():
    """SIGKILLed Fast DDS processes leave /dev/shm segments behind; clear stale ones."""
    fastdds = shutil.which('fastdds') or str(Path(sys.executable).with_name('fastdds'))
    if Path(fastdds).exists():
        subprocess.run([fastdds, 'shm', 'clean'], stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, timeout=30, check=False)


def run_graph(scenario: Scenario, **kwargs) -> GraphResult:
    """Convenience: ``GraphRun(scenario, **kwargs).run()``."""
    timeout = kwargs.pop('timeout', None)
    return GraphRun(scenario, **kwargs).run(timeout)


__all__ += ['run_graph']
