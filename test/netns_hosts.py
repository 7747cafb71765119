"""Two network hosts on one machine: network namespaces joined by a veth pair (tests only).

Each host is a namespace holding ``lo`` and one end of the veth pair, with an address of a
private /30 on it and no other route: whatever runs inside can reach the other host and
nothing else (the machine's own interfaces are not in the namespace). Made and removed with
``ip`` (iproute2), as root. ``python test/netns_hosts.py sniff DEV`` (run inside a
namespace) counts the frames crossing the link, multicast apart, until SIGINT.
"""

from __future__ import annotations

import argparse
from collections.abc import Iterator, Sequence
import contextlib
from dataclasses import dataclass
import ipaddress
import itertools
import json
import os
from pathlib import Path
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from typing import IO, Any

from planar_robot.processes import die_with_parent, domain_env

POOL = ipaddress.ip_network('10.213.0.0/16')
"""Where the pairs' /30 networks are chosen (clear of the machine's own routes)."""
NAME = 'planar_robot-{pid}-{n}-{side}'
"""Namespace names: the creating process's pid makes them unique per run."""
STALE = re.compile(r'^planar_robot-(\d+)-\d+-[ab]$')
CAP_NET_ADMIN = 12
CAP_SYS_ADMIN = 21
COMMAND_TIMEOUT = 20.0
"""Seconds an ``ip`` command may take."""
ETH_P_ALL = 0x0003
MULTICAST_V4 = ipaddress.ip_network('224.0.0.0/4')
_counter = itertools.count()


class NetnsError(RuntimeError):
    """An ``ip`` command failed; the message holds the command and what it printed."""


def netns_exec(netns: str) -> list[str]:
    """The command prefix that runs a command in network namespace ``netns`` (as root)."""
    if not netns or '/' in netns or netns in ('.', '..'):
        raise ValueError(f'not a network namespace name: {netns!r}')
    return ['ip', 'netns', 'exec', netns]


@dataclass(frozen=True)
class Host:
    """One network host: its namespace, its end of the link and its address on it."""

    netns: str
    link: str
    address: str

    @property
    def prefix(self) -> list[str]:
        """The command prefix that runs a command on this host."""
        return netns_exec(self.netns)


@dataclass(frozen=True)
class HostPair:
    """Two hosts joined by one veth pair on a private /30 ``network``."""

    a: Host
    b: Host
    network: ipaddress.IPv4Network


def ip(*args: str) -> str:
    """Run ``ip ARGS``; its stdout (``NetnsError`` if it fails)."""
    return _run(['ip', *args])


def _run(argv: list[str]) -> str:
    try:
        done = subprocess.run(argv, capture_output=True, text=True, timeout=COMMAND_TIMEOUT)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise NetnsError(f'{" ".join(argv)}: {exc}') from None
    if done.returncode != 0:
        raise NetnsError(f'{" ".join(argv)} exited {done.returncode}: '
                         f'{(done.stderr or done.stdout).strip()}')
    return done.stdout


def unavailable() -> str:
    """Why network namespaces cannot be made here ('' if they can: a probe was made)."""
    if not sys.platform.startswith('linux'):
        return f'network namespaces are Linux only (this is {sys.platform})'
    for tool in ('ip', 'ss', 'sysctl'):
        if shutil.which(tool) is None:
            return f'no `{tool}` command (iproute2, procps) to make and inspect network hosts'
    caps = _effective_capabilities()
    missing = [name for name, bit in (('CAP_SYS_ADMIN', CAP_SYS_ADMIN),
                                      ('CAP_NET_ADMIN', CAP_NET_ADMIN)) if not caps >> bit & 1]
    if missing:
        return (f'making network namespaces needs root ({" and ".join(missing)} missing; '
                f'uid {os.geteuid()})')
    probe = NAME.format(pid=os.getpid(), n=next(_counter), side='a')
    try:
        ip('netns', 'add', probe)
    except NetnsError as exc:
        return f'cannot make a network namespace here: {exc}'
    ip('netns', 'delete', probe)
    return ''


def _effective_capabilities() -> int:
    for line in Path('/proc/self/status').read_text().splitlines():
        if line.startswith('CapEff:'):
            return int(line.split()[1], 16)
    return 0


def host_routes() -> list[ipaddress.IPv4Network]:
    """The IPv4 networks the machine's own routing tables cover (default routes left out)."""
    kinds = {'unicast', 'local', 'broadcast', 'multicast', 'blackhole', 'unreachable',
             'prohibit', 'throw', 'anycast', 'nat'}
    nets = []
    for line in ip('-4', 'route', 'show', 'table', 'all').splitlines():
        words = line.split()
        if not words:
            continue
        dest = words[1] if words[0] in kinds and len(words) > 1 else words[0]
        if dest != 'default':
            nets.append(ipaddress.ip_network(dest, strict=False))
    return nets


def free_network(taken: Sequence[ipaddress.IPv4Network], start: int) -> ipaddress.IPv4Network:
    """The first /30 of ``POOL`` from the ``start``-th on (cyclic) that overlaps no ``taken``."""
    count = 2 ** (30 - POOL.prefixlen)
    for k in range(count):
        index = (start + k) % count
        net = ipaddress.ip_network((int(POOL.network_address) + 4 * index, 30))
        if not any(net.overlaps(t) for t in taken):
            return net
    raise NetnsError(f'every /30 of {POOL} overlaps a route of this machine')


def remove_stale() -> list[str]:
    """Delete this module's namespaces left by processes that no longer exist; their names."""
    removed = []
    for line in ip('netns', 'list').splitlines():
        match = STALE.match(line.split(' ')[0]) if line else None
        if match and not Path(f'/proc/{match.group(1)}').exists():
            ip('netns', 'delete', match.group(0))
            removed.append(match.group(0))
    return removed


@contextlib.contextmanager
def host_pair() -> Iterator[HostPair]:
    """Make two hosts joined by a veth pair for the block; remove them after, also on error.

    Host A gets the first address of a free /30, host B the second; IPv6 is off on the
    link (no link-local address, no router or listener traffic); ``lo`` is up in both.
    """
    remove_stale()
    n, pid = next(_counter), os.getpid()
    network = free_network(host_routes(), pid * 7 + n)
    first, second = list(network.hosts())
    a = Host(NAME.format(pid=pid, n=n, side='a'), f'prv{pid}{n}a', str(first))
    b = Host(NAME.format(pid=pid, n=n, side='b'), f'prv{pid}{n}b', str(second))
    made: list[str] = []
    try:
        for host in (a, b):
            ip('netns', 'add', host.netns)
            made.append(host.netns)
        ip('link', 'add', a.link, 'netns', a.netns, 'type', 'veth', 'peer', 'name', b.link,
           'netns', b.netns)
        for host in (a, b):
            if Path('/proc/sys/net/ipv6').exists():
                _run([*host.prefix, 'sysctl', '-qw', f'net.ipv6.conf.{host.link}.disable_ipv6=1'])
            ip('-n', host.netns, 'addr', 'add', f'{host.address}/{network.prefixlen}', 'dev',
               host.link)
            ip('-n', host.netns, 'link', 'set', 'lo', 'up')
            ip('-n', host.netns, 'link', 'set', host.link, 'up')
        yield HostPair(a, b, network)
    finally:
        errors = []
        for name in reversed(made):
            try:
                ip('netns', 'delete', name)
            except NetnsError as exc:
                errors.append(str(exc))
        if errors:
            raise NetnsError('; '.join(errors))


def namespaces() -> set[str]:
    """The names of the machine's named network namespaces."""
    return {line.split(' ')[0] for line in ip('netns', 'list').splitlines() if line}


def runs_in(netns: str, pid: int) -> bool:
    """Whether process ``pid`` is in network namespace ``netns``."""
    return (Path(f'/proc/{pid}/ns/net').stat().st_ino
            == Path('/run/netns', netns).stat().st_ino)


def links(netns: str) -> list[str]:
    """The names of the interfaces in ``netns``."""
    return [line.split(': ')[1].split('@')[0]
            for line in ip('-n', netns, '-o', 'link').splitlines()]


def addresses(netns: str) -> list[tuple[str, str, str]]:
    """The addresses in ``netns``: (interface, 'inet' or 'inet6', address/prefix length)."""
    return [tuple(line.split()[1:4]) for line in ip('-n', netns, '-o', 'addr').splitlines()]


def routes(netns: str) -> list[str]:
    """The IPv4 routes of ``netns``'s main table: 'destination dev interface' each."""
    out = []
    for line in ip('-n', netns, '-4', 'route', 'show').splitlines():
        words = line.split()
        out.append(f'{words[0]} dev {words[words.index("dev") + 1]}' if 'dev' in words
                   else line)
    return out


def multicast_groups(netns: str, link: str) -> set[str]:
    """The IPv4 multicast groups joined on ``link`` in ``netns``."""
    return {line.split()[1] for line in ip('-n', netns, 'maddr', 'show', 'dev', link).splitlines()
            if line.split()[:1] == ['inet']}


def udp_sockets(netns: str) -> list[tuple[str, int]]:
    """The bound UDP sockets of ``netns``: (local address, port)."""
    out = []
    for line in _run(['ss', '-N', netns, '-H', '-u', '-a', '-n']).splitlines():
        local = line.split()[3]
        address, _, port = local.rpartition(':')
        out.append((address, int(port)))
    return out


def host_env(domain_id: int, discovery: str, static_peers: Sequence[str] = (),
             base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment of a node inside a namespace: every variable that steers discovery set.

    ``discovery`` is ``ROS_AUTOMATIC_DISCOVERY_RANGE`` (SUBNET reaches the other host; only
    ever for processes inside a namespace); ``static_peers`` become ``ROS_STATIC_PEERS``.
    Anything else that would change discovery (``ROS_LOCALHOST_ONLY``, a discovery server,
    Fast DDS profile files, a transport choice) is removed.
    """
    if discovery not in ('SUBNET', 'LOCALHOST', 'OFF'):
        raise ValueError(f'discovery range must be SUBNET, LOCALHOST or OFF, got {discovery!r}')
    env = domain_env(domain_id, base)
    for name in ('ROS_LOCALHOST_ONLY', 'ROS_STATIC_PEERS', 'ROS_DISCOVERY_SERVER',
                 'ROS_SUPER_CLIENT', 'FASTRTPS_DEFAULT_PROFILES_FILE',
                 'FASTDDS_DEFAULT_PROFILES_FILE', 'RMW_FASTRTPS_USE_QOS_FROM_XML',
                 'FASTDDS_BUILTIN_TRANSPORTS', 'ROS_SECURITY_ENABLE'):
        env.pop(name, None)
    env['RMW_IMPLEMENTATION'] = 'rmw_fastrtps_cpp'
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = discovery
    if static_peers:
        env['ROS_STATIC_PEERS'] = ';'.join(static_peers)
    return env


class Sniffer:
    """Counts the frames on ``host.link`` from inside ``host``'s namespace until ``stop()``."""

    def __init__(self, host: Host, log_dir: Path, timeout: float = COMMAND_TIMEOUT) -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        self.log_path = log_dir / f'sniff-{host.link}.log'
        self._log: IO[str] = open(self.log_path, 'w', encoding='utf-8')  # noqa: SIM115
        self.popen = die_with_parent(
            [*host.prefix, sys.executable, __file__, 'sniff', host.link],
            stdout=self._log, stderr=subprocess.STDOUT, text=True, start_new_session=True,
            env={**os.environ, 'PYTHONUNBUFFERED': '1'})
        deadline = time.monotonic() + timeout
        while 'listening' not in self.log_path.read_text():
            if self.popen.poll() is not None or time.monotonic() > deadline:
                if self.popen.poll() is None:
                    self.popen.kill()
                self.popen.wait()
                self._log.close()
                raise NetnsError(f'the sniffer on {host.link} did not start: '
                                 f'{self.log_path.read_text()}')
            time.sleep(0.01)

    def stop(self) -> dict[str, Any]:
        """Stop it; what it counted (see ``count_frames``)."""
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGINT)
            try:
                self.popen.wait(timeout=COMMAND_TIMEOUT)
            except subprocess.TimeoutExpired:
                self.popen.kill()
                self.popen.wait()
        self._log.close()
        lines = self.log_path.read_text().splitlines()
        if self.popen.returncode != 0 or not lines:
            raise NetnsError(f'the sniffer exited {self.popen.returncode}: {lines}')
        return json.loads(lines[-1])


def classify(frame: bytes) -> tuple[str, str]:
    """The kind of an Ethernet frame and, for IPv4 unicast UDP, 'source>destination'."""
    if len(frame) < 14:
        return 'runt', ''
    ethertype = int.from_bytes(frame[12:14], 'big')
    if ethertype == 0x0806:
        return 'arp', ''
    if ethertype == 0x86DD:
        return 'ipv6', ''
    if ethertype != 0x0800 or len(frame) < 34:
        return 'other', ''
    src = ipaddress.IPv4Address(frame[26:30])
    dst = ipaddress.IPv4Address(frame[30:34])
    if dst in MULTICAST_V4:
        return 'ipv4_multicast', ''
    if frame[0:6] == b'\xff' * 6 or dst == ipaddress.IPv4Address('255.255.255.255'):
        return 'ipv4_broadcast', ''
    if frame[23] != socket.IPPROTO_UDP:
        return 'ipv4_other', f'{src}>{dst}'
    return 'udp', f'{src}>{dst}'


def count_frames(link: str, stop: list[int]) -> dict[str, Any]:
    """Count the frames on ``link`` (both directions) until ``stop`` is not empty.

    Returns ``{'frames': n, 'bytes': n, 'kinds': {kind: n}, 'udp': {'src>dst': [packets,
    bytes]}, 'ipv4_other': {'src>dst': n}}``, kinds as ``classify`` names them.
    """
    counts: dict[str, Any] = {'frames': 0, 'bytes': 0, 'kinds': {}, 'udp': {}, 'ipv4_other': {}}
    with socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ALL)) as sock:
        sock.bind((link, 0))
        sock.settimeout(0.1)
        print(f'listening on {link}', flush=True)
        while not stop:
            try:
                frame = sock.recv(65536)
            except TimeoutError:
                continue
            kind, flow = classify(frame)
            counts['frames'] += 1
            counts['bytes'] += len(frame)
            counts['kinds'][kind] = counts['kinds'].get(kind, 0) + 1
            if kind == 'udp':
                packets, size = counts['udp'].get(flow, (0, 0))
                counts['udp'][flow] = [packets + 1, size + len(frame)]
            elif kind == 'ipv4_other':
                counts['ipv4_other'][flow] = counts['ipv4_other'].get(flow, 0) + 1
    return counts


def main(argv: Sequence[str] | None = None) -> int:
    """``python test/netns_hosts.py sniff DEV``: count until SIGINT, print JSON."""
    p = argparse.ArgumentParser(prog='netns_hosts.py')
    sub = p.add_subparsers(dest='command', required=True)
    sniff = sub.add_parser('sniff', help='count the frames on an interface until SIGINT')
    sniff.add_argument('link')
    args = p.parse_args(argv)
    stop: list[int] = []
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda signum, _: stop.append(signum))
    try:
        counts = count_frames(args.link, stop)
    except OSError as exc:
        print(f'error: cannot listen on {args.link}: {exc}', flush=True)
        return 1
    print(json.dumps(counts, sort_keys=True), flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
