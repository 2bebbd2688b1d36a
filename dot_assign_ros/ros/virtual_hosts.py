# Copyright 2026 dot_assign_ros developers
# SPDX-License-Identifier: Apache-2.0

"""Hosts made of Linux network namespaces, joined by one virtual switch.

A graph spread over several real machines talks DDS over the network; on one Linux
machine the same is had with network namespaces: each "host" is a namespace with
its own loopback and one ``eth0`` (a veth pair into a switch namespace that holds a
bridge), addresses on a private /24 that exist only inside those namespaces. A
process started with :meth:`VirtualHosts.command` (``ip netns exec``) sees only its
host's interfaces, so with ``FASTDDS_BUILTIN_TRANSPORTS=UDPv4`` its DDS traffic
really crosses the network stack, and ``ip link set eth0 down`` on a host cuts it
off like an unplugged cable.

Needs root (CAP_SYS_ADMIN) and iproute2; :func:`unavailable` says why not, for a
test to skip. Nothing outside the run's own namespaces is touched, and
:meth:`VirtualHosts.close` removes them all (killing what still runs in them).
"""

from __future__ import annotations

import contextlib
import ctypes
import ipaddress
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
import threading
import time

__all__ = ['VirtualHosts', 'HostError', 'unavailable', 'HOST_ENVIRONMENT']

# What every process of a run across hosts needs: DDS over UDP only (no shared memory,
# which would bypass the network between namespaces of one kernel) and discovery on the
# subnet rather than localhost only.
HOST_ENVIRONMENT = {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4',
                    'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}

_NETNS_DIR = Path('/var/run/netns')
_CLONE_NEWNET = 0x40000000
_HOST_NAME = re.compile(r'[A-Za-z][A-Za-z0-9_]{0,15}')
_SETNS_LOCK = threading.Lock()


class HostError(RuntimeError):
    """A virtual host could not be made, used or removed (the ip command's message)."""


def _ip(*args, check: bool = True) -> subprocess.CompletedProcess:
    done = subprocess.run(['ip', *args], capture_output=True, text=True, check=False)
    if check and done.returncode != 0:
        raise HostError(f"ip {' '.join(args)}: {done.stderr.strip() or done.returncode}")
    return done


def unavailable() -> str:
    """Why virtual hosts cannot be made here ('' if they can)."""
    if shutil.which('ip') is None:
        return 'iproute2 (the ip command) is not installed'
    if os.geteuid() != 0:
        return 'network namespaces need root'
    probe = f'dar-probe-{os.getpid()}'
    done = _ip('netns', 'add', probe, check=False)
    if done.returncode != 0:
        return f'ip netns add failed: {done.stderr.strip()}'
    _ip('netns', 'del', probe, check=False)
    return ''


class VirtualHosts:
    """Namespaces ``names`` (host names, e.g. ``['ground', 'robots']``) on one switch.

    Host k gets address ``subnet``'s k+1-th address on its ``eth0``. The namespaces
    are named ``<prefix>-<host>`` (prefix: ``dar<pid>`` by default, so that runs in
    parallel never share one). Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, names, subnet: str = '10.231.0.0/24', prefix: str | None = None):
        names = list(names)
        if not names:
            raise ValueError('hosts: at least one host name is needed')
        for name in names:
            if not _HOST_NAME.fullmatch(str(name)):
                raise ValueError(f'host name {name!r} must be a letter, then up to 15 '
                                 'letters, digits or underscores')
        if len(set(names)) != len(names):
            raise ValueError(f'host names must be distinct, got {names}')
        network = ipaddress.ip_network(subnet)
        if network.num_addresses < len(names) + 2:
            raise ValueError(f'subnet {subnet} is too small for {len(names)} hosts')
        self.names = names
        self.prefix = prefix or f'dar{os.getpid()}'
        self.addresses = {name: f'{network[k + 1]}/{network.prefixlen}'
                          for k, name in enumerate(names)}
        self.switch = f'{self.prefix}-switch'
        self._made: list = []
        self._closed = False
        try:
            self._make()
        except BaseException:
            self.close()
            raise

    def namespace(self, host: str) -> str:
        """The network namespace of ``host``."""
        if host not in self.addresses:
            raise ValueError(f'unknown host {host!r}; the hosts are {self.names}')
        return f'{self.prefix}-{host}'

    def _add_namespace(self, namespace: str):
        _ip('netns', 'add', namespace)
        self._made.append(namespace)
        _ip('-n', namespace, 'link', 'set', 'lo', 'up')

    def _make(self):
        self._add_namespace(self.switch)
        _ip('-n', self.switch, 'link', 'add', 'br0', 'type', 'bridge')
        # Flood multicast (SPDP discovery) to every port: no IGMP querier here.
        _ip('-n', self.switch, 'link', 'set', 'br0', 'type', 'bridge', 'mcast_snooping', '0')
        _ip('-n', self.switch, 'link', 'set', 'br0', 'up')
        for k, host in enumerate(self.names):
            ns, port = self.namespace(host), f'port{k}'
            self._add_namespace(ns)
            _ip('-n', self.switch, 'link', 'add', port, 'type', 'veth', 'peer', 'name', 'eth0',
                'netns', ns)
            _ip('-n', self.switch, 'link', 'set', port, 'master', 'br0', 'up')
            _ip('-n', ns, 'addr', 'add', self.addresses[host], 'dev', 'eth0')
            _ip('-n', ns, 'link', 'set', 'eth0', 'up')
            # Multicast leaves by eth0 (there is no default route in a fresh namespace).
            _ip('-n', ns, 'route', 'add', '224.0.0.0/4', 'dev', 'eth0')

    def command(self, host: str, argv) -> list:
        """``argv`` run inside ``host`` (``ip netns exec`` execs it: same pid)."""
        return ['ip', 'netns', 'exec', self.namespace(host), *argv]

    def set_link(self, host: str, up: bool):
        """Plug (``up``) or unplug ``host``'s cable: its eth0 up or down."""
        _ip('-n', self.namespace(host), 'link', 'set', 'eth0', 'up' if up else 'down')

    def link_counters(self, host: str) -> dict:
        """``host``'s eth0 traffic so far (``rx_bytes``, ``tx_bytes``, ``rx/tx_packets``)."""
        import json
        done = _ip('-j', '-s', '-n', self.namespace(host), 'link', 'show', 'eth0')
        stats = json.loads(done.stdout)[0]['stats64']
        return {'rx_bytes': stats['rx']['bytes'], 'tx_bytes': stats['tx']['bytes'],
                'rx_packets': stats['rx']['packets'], 'tx_packets': stats['tx']['packets']}

    def pids(self, host: str) -> list:
        """Processes running inside ``host`` now."""
        done = _ip('netns', 'pids', self.namespace(host), check=False)
        return [int(p) for p in done.stdout.split()]

    @contextlib.contextmanager
    def entered(self, host: str):
        """Run the body with the calling thread inside ``host``'s namespace.

        Sockets and threads made meanwhile (an rclpy context and its DDS participant,
        say) stay in ``host`` afterwards; the thread itself goes back where it was.
        """
        libc = ctypes.CDLL(None, use_errno=True)
        with _SETNS_LOCK, open('/proc/thread-self/ns/net') as home, \
                open(_NETNS_DIR / self.namespace(host)) as there:
            if libc.setns(there.fileno(), _CLONE_NEWNET) != 0:
                raise HostError(f'setns into {host}: {os.strerror(ctypes.get_errno())}')
            try:
                yield
            finally:
                if libc.setns(home.fileno(), _CLONE_NEWNET) != 0:
                    raise HostError('setns back: ' + os.strerror(ctypes.get_errno()))

    def close(self):
        """Kill whatever still runs in the hosts, remove every namespace (again: nothing)."""
        if self._closed:
            return
        self._closed = True
        for namespace in self._made:
            for _ in range(50):
                done = _ip('netns', 'pids', namespace, check=False)
                pids = [int(p) for p in done.stdout.split()]
                if not pids:
                    break
                for pid in pids:
                    with contextlib.suppress(ProcessLookupError):
                        os.kill(pid, signal.SIGKILL)
                time.sleep(0.02)
        for namespace in reversed(self._made):
            _ip('netns', 'del', namespace, check=False)
        self._made = []

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
        return False
