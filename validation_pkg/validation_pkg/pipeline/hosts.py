"""
Hosts on one machine: Linux network namespaces joined by a virtual bridge; no rclpy here.

Each host is a network namespace with one veth interface `eth0` (10.200.0.10, .11, ...) whose
peer is a port of a bridge that lives in a namespace of its own (the switch), so nothing is
added to the machine's own network: the addresses exist only inside these namespaces and are
never routed outside. Each host gets a multicast route on eth0 (without one a multicast send
fails with "Network is unreachable", and DDS discovery is multicast).

A link condition is applied to every bridge port's egress, i.e. to the cable into each host:
a rate cap with `tbf`; a loss rate with a classic-BPF classifier (the kernel's random number,
`ld rand`) that sends that fraction of packets into an htb class whose leaf pfifo holds
nothing, so the kernel drops and counts them (the machines this was built on have no
`netem` and no `gact` action, but `cls_bpf`, `htb` and `pfifo`); a delay with `netem` where the
kernel has it, otherwise `LinkUnsupported` names the reason.

Every cable has one MTU (1500 bytes, Ethernet's, by default; `mtu_bytes=9000` makes the
jumbo-frame link of a 10 GbE network, both ends of each veth, the bridge following them).

Teardown deletes the namespaces (their veths go with them) and always runs: the context
manager's exit, and `remove_stale()` for the sets of a process that died.
"""
from __future__ import annotations

import ctypes
from dataclasses import dataclass
import json
import os
from pathlib import Path
import re
import shutil
import signal
import subprocess
from typing import Callable, Sequence

from validation_pkg.errors import PipelineError

SUBNET_PREFIX = '10.200.0.'
FIRST_HOST_OCTET = 10
NETMASK_BITS = 24
MULTICAST_ROUTE = '224.0.0.0/4'
HOST_IFACE = 'eth0'
# Ethernet's MTU, and a jumbo frame's (the largest the common 10 GbE NICs and switches take).
ETHERNET_MTU_BYTES = 1500
JUMBO_MTU_BYTES = 9000
BRIDGE = 'br0'
NAME_PREFIX = 'itk'
# Every `ip`/`tc` call is bounded: a hung call fails the set-up instead of the run.
COMMAND_TIMEOUT_S = 10.0
# tbf's bucket: one 64 KB DDS fragment burst; the queue: 50 ms of the rate before a drop.
TBF_BURST_BYTES = 65536
TBF_LATENCY_MS = 50
# htb classes that carry the traffic; the loss class drains into a pfifo of limit 0.
HTB_RATE = '10gbit'
HTB_R2Q = 100000
U32_RANGE = 2**32
_CLONE_NEWNET = 0x40000000
_NETNS_DIR = Path('/run/netns')


class HostsUnavailable(PipelineError):
    """Network namespaces cannot be made here (not root, no `ip`, or the kernel refuses)."""


class LinkUnsupported(PipelineError):
    """The kernel cannot emulate a link condition (e.g. no `netem` for a delay)."""


@dataclass(frozen=True)
class LinkCondition:
    """What every cable into a host does: a rate cap, a loss rate, a delay (None: nothing)."""

    name: str = 'clean'
    rate_mbit: float | None = None
    loss_percent: float | None = None
    delay_ms: float | None = None
    jitter_ms: float = 0.0

    def describe(self) -> str:
        """Return the condition in words, for reports."""
        parts = []
        if self.rate_mbit is not None:
            parts.append(f'{self.rate_mbit:g} Mbit/s cap')
        if self.loss_percent is not None:
            parts.append(f'{self.loss_percent:g} % loss')
        if self.delay_ms is not None:
            parts.append(f'{self.delay_ms:g} ms +- {self.jitter_ms:g} ms delay')
        return ', '.join(parts) or 'clean link'


def missing_requirements() -> str | None:
    """Return why namespaces cannot be made here, None when they can be tried."""
    if os.geteuid() != 0:
        return 'network namespaces need root (run as root, as CI does)'
    for tool in ('ip', 'tc'):
        if shutil.which(tool) is None:
            return f'the {tool!r} command (iproute2) is not installed'
    return None


def _run(cmd: Sequence[str], check: bool = True) -> subprocess.CompletedProcess:
    """Run one ip/tc command, bounded in time; a failure is a PipelineError with its output."""
    try:
        done = subprocess.run(list(cmd), capture_output=True, text=True,
                              timeout=COMMAND_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise PipelineError(f'{" ".join(cmd)}: no answer in {COMMAND_TIMEOUT_S:g} s') from None
    if check and done.returncode != 0:
        raise PipelineError(f'{" ".join(cmd)}: {(done.stderr or done.stdout).strip()}')
    return done


def _namespaces() -> list[str]:
    """Return the names of the machine's named network namespaces."""
    listing = _run(['ip', 'netns', 'list'], check=False).stdout
    return [line.split()[0] for line in listing.splitlines() if line.strip()]


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale() -> list[str]:
    """Delete the namespace sets of processes that no longer run; return their names."""
    removed = []
    for name in _namespaces():
        found = re.fullmatch(rf'{NAME_PREFIX}(\d+)x\d+-\w+', name)
        if found and not _pid_alive(int(found.group(1))):
            _delete_namespace(name)
            removed.append(name)
    return removed


def _delete_namespace(name: str) -> None:
    """Kill what still runs in a namespace of ours (by pid), then delete the namespace."""
    pids = _run(['ip', 'netns', 'pids', name], check=False).stdout.split()
    for pid in pids:
        if pid == str(os.getpid()):
            continue  # run_pipeline itself, whose monitor thread sat on this host
        try:
            os.kill(int(pid), signal.SIGKILL)
        except (ProcessLookupError, ValueError):
            pass
    _run(['ip', 'netns', 'del', name], check=False)


def loss_bytecode(loss_fraction: float) -> str:
    """
    Return a classic-BPF program for `tc filter ... bpf bytecode` that matches a fraction.

    `ld rand` (SKF_AD_OFF + SKF_AD_RANDOM) loads a random u32; above the threshold the
    program returns 0 (no match: the default class), else -1 (the filter's class, dropped).
    """
    threshold = min(U32_RANGE - 1, max(0, round(loss_fraction * U32_RANGE) - 1))
    ld_rand = (0x20, 0, 0, U32_RANGE - 4096 + 56)
    jgt = (0x25, 0, 1, threshold)
    ret_pass = (0x06, 0, 0, 0)
    ret_drop = (0x06, 0, 0, U32_RANGE - 1)
    prog = [ld_rand, jgt, ret_pass, ret_drop]
    return f'{len(prog)},' + ','.join(' '.join(str(v) for v in ins) for ins in prog)


class VirtualHosts:
    """
    Build hosts as network namespaces on one bridge; tear them down on exit, always.

    Use as a context manager: `with VirtualHosts(['camera', 'tracker', 'recorder']) as hosts:`
    then `hosts.command('camera', argv)` for a process on that host.
    """

    _serial = 0

    def __init__(self, hosts: Sequence[str], condition: LinkCondition = LinkCondition(),
                 mtu_bytes: int = ETHERNET_MTU_BYTES) -> None:
        if not 576 <= mtu_bytes <= JUMBO_MTU_BYTES:
            raise PipelineError(f'MTU {mtu_bytes}: expected 576..{JUMBO_MTU_BYTES} bytes')
        if not hosts or len(set(hosts)) != len(hosts):
            raise PipelineError(f'hosts must be distinct names, got {list(hosts)}')
        for host in hosts:
            if not re.fullmatch(r'[a-z][a-z0-9]{0,11}', host):
                raise PipelineError(f'host name {host!r}: lower-case letters and digits, '
                                    'up to 12')
        VirtualHosts._serial += 1
        self.tag = f'{NAME_PREFIX}{os.getpid()}x{VirtualHosts._serial}'
        self.hosts = tuple(hosts)
        self.condition = condition
        self.mtu_bytes = mtu_bytes
        self._made: list[str] = []

    def namespace(self, host: str) -> str:
        """Return the namespace name of a host ('switch' is the bridge's)."""
        return f'{self.tag}-{host}'

    def address(self, host: str) -> str:
        """Return the host's address on the bridge."""
        return f'{SUBNET_PREFIX}{FIRST_HOST_OCTET + self.hosts.index(host)}'

    def port(self, host: str) -> str:
        """Return the name of the switch end of a host's cable (a bridge member)."""
        return f'p{self.hosts.index(host)}'

    def command(self, host: str, argv: Sequence[str]) -> list[str]:
        """Return argv run on a host (`ip netns exec` execs it: same pid, same signals)."""
        return ['ip', 'netns', 'exec', self.namespace(host), *argv]

    def __enter__(self) -> 'VirtualHosts':
        """Build the hosts; on any failure remove what was made and raise."""
        reason = missing_requirements()
        if reason is not None:
            raise HostsUnavailable(reason)
        remove_stale()
        try:
            self._build()
        except BaseException:
            self.close()
            raise
        return self

    def __exit__(self, *_exc: object) -> None:
        """Remove the hosts, whatever happened inside."""
        self.close()

    def _ns(self, name: str) -> str:
        _run(['ip', 'netns', 'add', name])
        self._made.append(name)
        return name

    def _build(self) -> None:
        switch = self._ns(self.namespace('switch'))
        _run(['ip', '-n', switch, 'link', 'add', BRIDGE, 'type', 'bridge',
              'mcast_snooping', '0'])
        _run(['ip', '-n', switch, 'link', 'set', BRIDGE, 'up'])
        for host in self.hosts:
            ns = self._ns(self.namespace(host))
            _run(['ip', 'link', 'add', HOST_IFACE, 'netns', ns, 'mtu', str(self.mtu_bytes),
                  'type', 'veth', 'peer', 'name', self.port(host), 'netns', switch, 'mtu',
                  str(self.mtu_bytes)])
            _run(['ip', '-n', switch, 'link', 'set', self.port(host), 'master', BRIDGE, 'up'])
            _run(['ip', '-n', ns, 'addr', 'add', f'{self.address(host)}/{NETMASK_BITS}', 'dev',
                  HOST_IFACE])
            _run(['ip', '-n', ns, 'link', 'set', 'lo', 'up'])
            _run(['ip', '-n', ns, 'link', 'set', HOST_IFACE, 'up'])
            _run(['ip', '-n', ns, 'route', 'add', MULTICAST_ROUTE, 'dev', HOST_IFACE])
            self._apply_condition(switch, self.port(host))

    def _apply_condition(self, ns: str, dev: str) -> None:
        c = self.condition
        tc = ['ip', 'netns', 'exec', ns, 'tc']
        if c.delay_ms is not None:
            netem = ['qdisc', 'add', 'dev', dev, 'root', 'netem', 'delay', f'{c.delay_ms}ms',
                     f'{c.jitter_ms}ms']
            done = _run(tc + netem, check=False)
            if done.returncode != 0:
                raise LinkUnsupported(f'delay: the kernel cannot emulate it (tc netem: '
                                      f'{done.stderr.strip()})')
            if c.rate_mbit is not None or c.loss_percent is not None:
                raise LinkUnsupported('delay with a rate cap or loss: not built here')
            return
        if c.rate_mbit is not None and c.loss_percent is not None:
            raise LinkUnsupported('a rate cap and loss together: not built here')
        if c.rate_mbit is not None:
            _run(tc + ['qdisc', 'add', 'dev', dev, 'root', 'tbf', 'rate',
                       f'{c.rate_mbit}mbit', 'burst', str(TBF_BURST_BYTES), 'latency',
                       f'{TBF_LATENCY_MS}ms'])
        if c.loss_percent is not None:
            _run(tc + ['qdisc', 'add', 'dev', dev, 'root', 'handle', '1:', 'htb', 'default',
                       '10', 'r2q', str(HTB_R2Q)])
            for cls in ('1:10', '1:20'):
                _run(tc + ['class', 'add', 'dev', dev, 'parent', '1:', 'classid', cls, 'htb',
                           'rate', HTB_RATE])
            _run(tc + ['qdisc', 'add', 'dev', dev, 'parent', '1:20', 'handle', '20:', 'pfifo',
                       'limit', '0'])
            _run(tc + ['filter', 'add', 'dev', dev, 'parent', '1:', 'protocol', 'all', 'prio',
                       '1', 'bpf', 'bytecode', loss_bytecode(c.loss_percent / 100.0),
                       'classid', '1:20'])

    def link_counters(self) -> dict[str, dict[str, int]]:
        """
        Return per host the bytes and packets its cable delivered and the packets it dropped.

        `sent_bytes` and `sent_packets` are the bridge port's transmit counters (what reached
        the host); `dropped` is the drops of the port's qdiscs (`tc -s qdisc`: the loss rule's
        pfifo, the rate cap's queue overflowing), 0 on a clean link.
        """
        out: dict[str, dict[str, int]] = {}
        switch = self.namespace('switch')
        for host in self.hosts:
            port = self.port(host)
            link = json.loads(_run(['ip', '-n', switch, '-j', '-s', 'link', 'show', 'dev',
                                    port]).stdout)[0]
            tx = link.get('stats64', link.get('stats', {})).get('tx', {})
            qdiscs = _run(['ip', 'netns', 'exec', switch, 'tc', '-s', 'qdisc', 'show', 'dev',
                           port]).stdout
            # Drops happen in the leaf qdiscs; a parent (htb) repeats them: keep the leaves.
            drops = [int(v) for kind, v in re.findall(r'qdisc (\w+) .*?\(dropped (\d+)',
                                                      qdiscs, re.S) if kind != 'htb']
            out[host] = {'sent_bytes': int(tx.get('bytes', 0)),
                         'sent_packets': int(tx.get('packets', 0)),
                         'dropped': sum(drops), **self.udp_counters(host)}
        return out

    def udp_counters(self, host: str) -> dict[str, int]:
        """
        Return the host's UDP datagrams received and lost in its sockets' full buffers.

        `udp_receive_buffer_errors` (RcvbufErrors of /proc/net/snmp, per namespace) counts
        datagrams the kernel dropped because a reader did not empty its socket in time: a
        loss on the host, not on the cable.
        """
        text = _run(['ip', 'netns', 'exec', self.namespace(host), 'cat',
                     '/proc/net/snmp']).stdout
        rows = [line.split()[1:] for line in text.splitlines() if line.startswith('Udp:')]
        if len(rows) < 2:
            return {}
        values = dict(zip(rows[0], rows[1]))
        return {'udp_datagrams_received': int(values.get('InDatagrams', 0)),
                'udp_receive_buffer_errors': int(values.get('RcvbufErrors', 0))}

    def close(self) -> None:
        """Delete every namespace made (hosts first, then the switch); never raises."""
        for name in reversed(self._made):
            try:
                _delete_namespace(name)
            except PipelineError:
                pass
        self._made.clear()


def _setns(path: Path) -> None:
    libc = ctypes.CDLL(None, use_errno=True)
    fd = os.open(path, os.O_RDONLY)
    try:
        if libc.setns(fd, _CLONE_NEWNET) != 0:
            raise HostsUnavailable(f'cannot enter the network namespace {path}: '
                                   f'{os.strerror(ctypes.get_errno())}')
    finally:
        os.close(fd)


def enter_namespace(hosts: VirtualHosts, host: str) -> Callable[[], None]:
    """
    Move the calling thread (and the threads it starts later) into a host's namespace.

    For run_pipeline's own monitor node: call it before rclpy starts any thread. Return a
    function that moves the calling thread back to the namespace it was in.
    """
    home = os.open('/proc/thread-self/ns/net', os.O_RDONLY)
    try:
        _setns(_NETNS_DIR / hosts.namespace(host))
    except BaseException:
        os.close(home)
        raise

    def back() -> None:
        try:
            _setns(Path(f'/proc/self/fd/{home}'))
        finally:
            os.close(home)
    return back
