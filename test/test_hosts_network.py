"""
Virtual hosts (network namespaces on one bridge): links, multicast, loss and rate, teardown.

These need root (network namespaces), as CI has; without it every test here is reported as
skipped with the reason, never as passed. The pure parts (the BPF loss program, the CLI's
link options) run everywhere.
"""
import argparse
import importlib.util
import json
from pathlib import Path
import subprocess
import sys
import time
from xml.etree import ElementTree

import pytest
from validation_pkg.errors import PipelineError
from validation_pkg.pipeline.hosts import (ETHERNET_MTU_BYTES, JUMBO_MTU_BYTES, LinkCondition,
                                           loss_bytecode, missing_requirements, VirtualHosts)
from validation_pkg.pipeline.network_run import (add_network_arguments, JUMBO_PROFILE_FILE,
                                                 link_condition, NETWORK_PROFILE_FILE,
                                                 NetworkSetup)

ROOT = Path(__file__).resolve().parents[1]
NEEDS_ROOT = pytest.mark.skipif(missing_requirements() is not None,
                                reason=f'not run: {missing_requirements()}')

# A receiver that counts datagrams on a port (unicast and the group) until 3 s of silence,
# and a sender of N datagrams; both bounded in time by the subprocess timeouts below.
RECEIVER = """
import socket, struct, sys
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
s.bind(('', 7411))
group = struct.pack('4s4s', socket.inet_aton('239.255.0.1'), socket.inet_aton('0.0.0.0'))
s.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, group)
print('ready', flush=True)
s.settimeout(float(sys.argv[1]))
n = nbytes = 0
try:
    while True:
        nbytes += len(s.recv(65536))
        n += 1
        s.settimeout(3.0)
except socket.timeout:
    pass
print(n, nbytes, flush=True)
"""
SENDER = """
import socket, sys, time
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
count, size, pause_s = int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
for _ in range(count):
    s.sendto(b'x' * size, (sys.argv[1], 7411))
    if pause_s:
        time.sleep(pause_s)
"""


def _resolve_neighbour(hosts: VirtualHosts, src: str, dst: str) -> None:
    """
    Give src a permanent neighbour entry for dst's address.

    Otherwise the first datagrams wait for ARP, the loss rule may drop the ARP request itself
    (the kernel retries after 1 s), and the kernel silently drops what does not fit its queue
    of unresolved packets: losses that no counter shows.
    """
    def links(host: str) -> list[dict]:
        out = subprocess.run(['ip', '-n', hosts.namespace(host), '-j', 'addr', 'show'],
                             capture_output=True, text=True, check=True, timeout=10).stdout
        return [link for link in json.loads(out) if link.get('ifname') != 'lo']

    target = hosts.address(dst)
    mac = next(link['address'] for link in links(dst)
               if any(a.get('local') == target for a in link.get('addr_info', [])))
    dev = next(link['ifname'] for link in links(src)
               if any(a.get('family') == 'inet' for a in link.get('addr_info', [])))
    subprocess.run(['ip', '-n', hosts.namespace(src), 'neigh', 'replace', target, 'lladdr',
                    mac, 'dev', dev, 'nud', 'permanent'], check=True, timeout=10)


def _send_and_count(hosts: VirtualHosts, src: str, dst: str, to_address: str, count: int,
                    size: int, pause_s: float) -> tuple[int, int]:
    """Return (datagrams, bytes) the receiver on dst got of count sent from src."""
    if to_address == hosts.address(dst):
        _resolve_neighbour(hosts, src, dst)
    rx = subprocess.Popen(hosts.command(dst, [sys.executable, '-c', RECEIVER, '5']),
                          stdout=subprocess.PIPE, text=True)
    try:
        assert rx.stdout.readline().strip() == 'ready'
        sent_at = time.monotonic()
        subprocess.run(hosts.command(src, [sys.executable, '-c', SENDER, to_address,
                                           str(count), str(size), str(pause_s)]),
                       check=True, timeout=60)
        _send_and_count.send_s = time.monotonic() - sent_at
        out, _ = rx.communicate(timeout=30)
    finally:
        if rx.poll() is None:
            rx.kill()
            rx.wait(timeout=5)
    n, nbytes = (int(v) for v in out.split())
    return n, nbytes


def _namespaces() -> str:
    return subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True,
                          timeout=10).stdout


def test_loss_program_threshold():
    # ld rand; jgt threshold; ret 0 (pass); ret -1 (the drop class)
    prog = loss_bytecode(0.01)
    count, *ins = prog.split(',')
    assert count == '4' and len(ins) == 4
    assert ins[0] == '32 0 0 4294963256'
    assert ins[1] == f'37 0 1 {round(0.01 * 2**32) - 1}'
    assert ins[2:] == ['6 0 0 0', '6 0 0 4294967295']


def test_link_options_checked():
    parser = argparse.ArgumentParser()
    add_network_arguments(parser)
    with pytest.raises(PipelineError, match='--link-loss needs --hosts'):
        link_condition(parser.parse_args(['--link-loss', '1']))
    with pytest.raises(PipelineError, match='percentage'):
        link_condition(parser.parse_args(['--hosts', '--link-loss', '100']))
    c = link_condition(parser.parse_args(['--hosts', '--link-rate', '100']))
    assert c.rate_mbit == 100.0 and c.describe() == '100 Mbit/s cap'


def test_jumbo_option_chooses_the_jumbo_profile_and_cables():
    parser = argparse.ArgumentParser()
    add_network_arguments(parser)
    with pytest.raises(PipelineError, match='--jumbo needs --network or --hosts'):
        NetworkSetup(parser.parse_args(['--jumbo']), Path)
    local = Path('local.xml')
    for argv, profile, mtu in ((['--network'], NETWORK_PROFILE_FILE, None),
                               (['--network', '--jumbo'], JUMBO_PROFILE_FILE, None),
                               (['--hosts'], NETWORK_PROFILE_FILE, ETHERNET_MTU_BYTES),
                               (['--hosts', '--jumbo'], JUMBO_PROFILE_FILE, JUMBO_MTU_BYTES)):
        setup = NetworkSetup(parser.parse_args(argv), Path)
        assert setup.profile(lambda: local) == Path(profile), argv
        assert (setup.hosts.mtu_bytes if setup.hosts else None) == mtu, argv
    assert NetworkSetup(parser.parse_args([]), Path).profile(lambda: local) == local
    with pytest.raises(PipelineError, match='MTU 9001'):
        VirtualHosts(['camera'], mtu_bytes=9001)


@NEEDS_ROOT
def test_jumbo_cables_carry_a_jumbo_datagram_in_one_frame():
    # 100 datagrams of 8972 bytes (the jumbo profile's): one frame each on MTU 9000 cables,
    # 7 IP fragments each on Ethernet's (plus a few ARP and IPv6 packets on either).
    frames = {}
    for mtu in (JUMBO_MTU_BYTES, ETHERNET_MTU_BYTES):
        with VirtualHosts(['camera', 'tracker'], mtu_bytes=mtu) as hosts:
            n, nbytes = _send_and_count(hosts, 'camera', 'tracker', hosts.address('tracker'),
                                        100, JUMBO_MTU_BYTES - 28, 0.001)
            assert (n, nbytes) == (100, 100 * (JUMBO_MTU_BYTES - 28)), mtu
            frames[mtu] = hosts.link_counters()['tracker']['sent_packets']
    assert 100 <= frames[JUMBO_MTU_BYTES] <= 120
    assert 700 <= frames[ETHERNET_MTU_BYTES] <= 720


@NEEDS_ROOT
def test_hosts_reach_each_other_unicast_and_multicast():
    with VirtualHosts(['camera', 'tracker', 'recorder']) as hosts:
        names = _namespaces()
        for host in ('camera', 'tracker', 'recorder', 'switch'):
            assert hosts.namespace(host) in names
        n, _ = _send_and_count(hosts, 'camera', 'tracker', hosts.address('tracker'), 200,
                               1000, 0.0005)
        assert n == 200
        # Multicast (DDS discovery) through the bridge, thanks to each host's route.
        n, _ = _send_and_count(hosts, 'camera', 'recorder', '239.255.0.1', 200, 1000, 0.0005)
        assert n == 200
        counters = hosts.link_counters()
        assert counters['tracker']['sent_packets'] >= 200
        assert counters['tracker']['dropped'] == 0
    assert hosts.tag not in _namespaces()


@NEEDS_ROOT
def test_loss_rule_drops_and_counts_its_fraction():
    with VirtualHosts(['camera', 'tracker'], LinkCondition(loss_percent=10.0)) as hosts:
        sent = 4000
        n, _ = _send_and_count(hosts, 'camera', 'tracker', hosts.address('tracker'), sent,
                               200, 0.0002)
        counters = hosts.link_counters()['tracker']
        dropped = counters['dropped']
        # Binomial: 400 +- 19 expected; 6 sigma either side.
        assert 280 <= dropped <= 520
        # Every datagram lost is counted: by the cable (which also drops a few ARP and IPv6
        # packets) or, on a starved machine, by the receiver's full socket buffer.
        assert dropped - 10 <= sent - n <= dropped + counters['udp_receive_buffer_errors']


@NEEDS_ROOT
def test_rate_cap_limits_throughput():
    with VirtualHosts(['camera', 'tracker'], LinkCondition(rate_mbit=20.0)) as hosts:
        # 3000 x 8 KB = 24 MB offered as fast as the sender can: far above 20 Mbit/s.
        n, nbytes = _send_and_count(hosts, 'camera', 'tracker', hosts.address('tracker'),
                                    3000, 8000, 0.0)
        send_s = _send_and_count.send_s
        counters = hosts.link_counters()['tracker']
    # What arrived fits the cap over the sending time plus the queue (50 ms), the bucket
    # (64 KB) and the sender's start-up (about 0.1 s, counted in send_s); measured: 0.54 MB
    # of 24 MB in 0.7 s, the rest dropped and counted (17465 fragments).
    assert nbytes * 8 / 1e6 <= 20.0 * (send_s + 0.05) + 0.6
    assert n < 3000 and counters['dropped'] >= 1000


@NEEDS_ROOT
def test_teardown_runs_when_the_body_fails():
    with pytest.raises(RuntimeError):
        with VirtualHosts(['camera', 'tracker']) as hosts:
            tag = hosts.tag
            assert tag in _namespaces()
            raise RuntimeError('a failing test body')
    assert tag not in _namespaces()


def test_launch_file_network_argument(monkeypatch):
    # The launch file with network:=true sets the network profile and subnet discovery.
    path = Path(__file__).with_name('test_launch_file_agreement.py')
    spec = importlib.util.spec_from_file_location('launch_agreement', path)
    agreement = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(agreement)
    actions, _ = agreement._run_launch_file(monkeypatch, network='true')
    env = dict(a.args for a in actions if type(a).__name__ == 'SetEnvironmentVariable')
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']).name == 'fastdds_network_profile.xml'
    reliable = {a.kwargs['name'] for a in actions if type(a).__name__ == 'Node'
                and a.kwargs['parameters'][-1].get('image_reliable')}
    assert reliable == {'sim_node', 'tracker_node'}
    actions, _ = agreement._run_launch_file(monkeypatch, network='jumbo')
    env = dict(a.args for a in actions if type(a).__name__ == 'SetEnvironmentVariable')
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'
    assert Path(env['FASTRTPS_DEFAULT_PROFILES_FILE']).name == \
        'fastdds_network_jumbo_profile.xml'
    actions, _ = agreement._run_launch_file(monkeypatch, network='false')
    assert not [a for a in actions if type(a).__name__ == 'SetEnvironmentVariable']


def test_network_profile_is_udp_only_with_large_buffers():
    root = ElementTree.parse(ROOT / 'validation_pkg' / 'config' /
                             'fastdds_network_profile.xml').getroot()
    ns = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    kinds = [t.text for t in root.findall('.//f:transport_descriptor/f:type', ns)]
    assert kinds == ['UDPv4']
    assert root.find('.//f:useBuiltinTransports', ns).text == 'false'
    for tag in ('sendBufferSize', 'receiveBufferSize'):
        # Four 900 KB images in flight; the kernel's rmem_max/wmem_max here is 4 MiB.
        assert int(root.find(f'.//f:{tag}', ns).text) >= 4 * 640 * 480 * 3


def test_jumbo_profile_is_the_network_profile_with_jumbo_datagrams():
    ns = {'f': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}
    config = ROOT / 'validation_pkg' / 'config'
    trees = {}
    for name in ('fastdds_network_profile.xml', 'fastdds_network_jumbo_profile.xml'):
        root = ElementTree.parse(config / name).getroot()
        size = root.find('.//f:maxMessageSize', ns)
        trees[name] = int(size.text)
        size.text = ''
        for node in root.iter():  # the transport's id differs by name only
            if node.tag.endswith('transport_id'):
                node.text = ''
        trees[name, 'rest'] = ElementTree.tostring(root)
    # one Ethernet frame, one jumbo frame, less the IP and UDP headers
    assert trees['fastdds_network_profile.xml'] <= ETHERNET_MTU_BYTES - 28
    assert trees['fastdds_network_jumbo_profile.xml'] == JUMBO_MTU_BYTES - 28
    assert trees['fastdds_network_profile.xml', 'rest'] == \
        trees['fastdds_network_jumbo_profile.xml', 'rest']
