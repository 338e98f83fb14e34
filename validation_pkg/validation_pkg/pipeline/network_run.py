"""
run_pipeline over a network: the network Fast DDS profile, and the nodes on virtual hosts.

`--network` gives every process the UDP-only profile (`fastdds_network_profile.xml`) and
discovery on the subnet instead of this machine only; `--hosts` also puts the nodes on hosts
made of network namespaces (`hosts.VirtualHosts`): the simulator on `camera`, the tracker and
the kinematics on `tracker`, the recorder and run_pipeline's own monitor on `recorder`, with an
optional link condition on every cable. No rclpy here.
"""
from __future__ import annotations

import argparse
from dataclasses import asdict
import json
from pathlib import Path
import sys
from typing import Callable

from common_pkg.output_files import write_text_atomic
from validation_pkg.errors import PipelineError
from validation_pkg.pipeline.hosts import (enter_namespace, ETHERNET_MTU_BYTES, JUMBO_MTU_BYTES,
                                           LinkCondition, VirtualHosts)

NETWORK_PROFILE_FILE = 'validation_pkg/config/fastdds_network_profile.xml'
# 8972-byte datagrams, one jumbo frame each: for links whose MTU is 9000 end to end.
JUMBO_PROFILE_FILE = 'validation_pkg/config/fastdds_network_jumbo_profile.xml'
HOSTS = ('camera', 'tracker', 'recorder')
NODE_HOSTS = {'sim_node': 'camera', 'tracker_node': 'tracker', 'kinematics_node': 'tracker',
              'recorder_node': 'recorder'}
MONITOR_HOST = 'recorder'
# The nodes with an image_transport parameter: the camera and its consumer.
TRANSPORT_NODES = ('sim_node', 'tracker_node')


def add_network_arguments(parser: argparse.ArgumentParser) -> None:
    """Add --network, --hosts and the link condition of --hosts."""
    group = parser.add_argument_group(
        'network', 'DDS between computers: the UDP profile and subnet discovery; with --hosts '
        'the nodes run on hosts made of network namespaces on one bridge (needs root)')
    group.add_argument('--network', action='store_true',
                       help='the network Fast DDS profile (UDP only, large socket buffers) and '
                            'discovery on the subnet (ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET)')
    group.add_argument('--hosts', action='store_true',
                       help='run sim_node on host camera, tracker_node and kinematics_node on '
                            'host tracker, recorder_node on host recorder (network namespaces '
                            'with 10.200.0.0/24 inside them only; implies --network)')
    group.add_argument('--jumbo', action='store_true',
                       help='with --network or --hosts: a jumbo-frame link (MTU 9000 on every '
                            'NIC and switch) and the profile that sends 8972-byte datagrams '
                            '(fastdds_network_jumbo_profile.xml; 7x fewer packets per raw '
                            'image); --hosts then gives its cables MTU 9000')
    group.add_argument('--image-transport', choices=('raw', 'compressed'), default='raw',
                       help="the camera's transport: raw (sensor_msgs/Image, 221 Mbit/s at "
                            '640x480 and 30 Hz) or compressed (JPEG CompressedImage on the '
                            'image topic + /compressed, for constrained links) (default raw)')
    group.add_argument('--jpeg-quality', type=int, default=None, metavar='Q',
                       help="with --image-transport compressed: the camera's JPEG quality, "
                            "1..100 (default: sim_node's, 90)")
    group.add_argument('--no-marker-mask', action='store_true',
                       help="sim_node without the band's visibility mask (raw mono8, 74 Mbit/s "
                            'at 640x480 and 30 Hz, reliable; PNG of about 2 KB a frame with '
                            '--image-transport compressed); the score then has no detection '
                            'metrics')
    group.add_argument('--link-loss', type=float, default=None, metavar='PCT',
                       help='with --hosts: drop this percentage of packets on every cable')
    group.add_argument('--link-rate', type=float, default=None, metavar='MBIT',
                       help='with --hosts: cap every cable at this rate (tc tbf)')
    group.add_argument('--link-delay', type=float, default=None, metavar='MS',
                       help='with --hosts: delay every packet (tc netem, where the kernel '
                            'has it; with --link-jitter)')
    group.add_argument('--link-jitter', type=float, default=0.0, metavar='MS',
                       help='with --link-delay: its jitter (default 0)')


def link_condition(args: argparse.Namespace) -> LinkCondition:
    """
    Return the link condition of the arguments.

    :raises PipelineError: a link option without --hosts, or a value out of range.
    """
    given = [n for n in ('link_loss', 'link_rate', 'link_delay')
             if getattr(args, n, None) is not None]
    if given and not args.hosts:
        raise PipelineError(f'--{given[0].replace("_", "-")} needs --hosts')
    if args.link_loss is not None and not 0.0 < args.link_loss < 100.0:
        raise PipelineError(f'--link-loss {args.link_loss:g}: expected a percentage in (0, 100)')
    if args.link_rate is not None and args.link_rate <= 0.0:
        raise PipelineError(f'--link-rate {args.link_rate:g}: expected a rate above 0 Mbit/s')
    if args.link_delay is not None and args.link_delay <= 0.0:
        raise PipelineError(f'--link-delay {args.link_delay:g}: expected a delay above 0 ms')
    return LinkCondition(name='link', rate_mbit=args.link_rate, loss_percent=args.link_loss,
                         delay_ms=args.link_delay, jitter_ms=args.link_jitter)


class NetworkSetup:
    """What --network and --hosts change in a run; a no-op without them."""

    def __init__(self, args: argparse.Namespace, share: Callable[[str], Path]) -> None:
        self.network = bool(args.network or args.hosts)
        self.jumbo = bool(getattr(args, 'jumbo', False))
        if self.jumbo and not self.network:
            raise PipelineError('--jumbo needs --network or --hosts')
        self.condition = link_condition(args)
        mtu_bytes = JUMBO_MTU_BYTES if self.jumbo else ETHERNET_MTU_BYTES
        self.hosts: VirtualHosts | None = (VirtualHosts(HOSTS, self.condition, mtu_bytes)
                                           if args.hosts else None)
        self._share = share
        self.image_transport = getattr(args, 'image_transport', 'raw')
        self.jpeg_quality = getattr(args, 'jpeg_quality', None)
        if self.jpeg_quality is not None and self.image_transport != 'compressed':
            raise PipelineError('--jpeg-quality needs --image-transport compressed')
        if self.jpeg_quality is not None and not 1 <= self.jpeg_quality <= 100:
            raise PipelineError(f'--jpeg-quality {self.jpeg_quality}: expected 1..100')
        self.marker_mask = not getattr(args, 'no_marker_mask', False)
        self._back: Callable[[], None] | None = None

    @property
    def discovery_range(self) -> str:
        """Return ROS_AUTOMATIC_DISCOVERY_RANGE for the run."""
        return 'SUBNET' if self.network else 'LOCALHOST'

    def profile(self, local: Callable[[], Path]) -> Path:
        """Return the Fast DDS profile: the network one, else what `local()` chooses."""
        if not self.network:
            return local()
        return self._share(JUMBO_PROFILE_FILE if self.jumbo else NETWORK_PROFILE_FILE)

    def enter(self) -> None:
        """Build the hosts and move this thread (the monitor-to-be) onto the recorder's."""
        if self.hosts is None:
            return
        self.hosts.__enter__()
        print(f'run_pipeline: hosts {", ".join(self.hosts.hosts)} on a bridge '
              f'({self.condition.describe()}, MTU {self.hosts.mtu_bytes}), namespaces '
              f'{self.hosts.tag}-*', file=sys.stderr)
        self._back = enter_namespace(self.hosts, MONITOR_HOST)

    def place(self, nodes: list) -> None:
        """Set the camera's transport; prefix each node's command to start on its host."""
        for node in nodes:
            if node.name in TRANSPORT_NODES:
                if self.image_transport != 'raw':
                    node.command = [*node.command, '-p',
                                    f'image_transport:={self.image_transport}']
                if self.network:
                    # A best-effort image is lost with any one of its ~650 fragments (900
                    # KB): at 0.1 % packet loss half of them; reliable resends the fragment.
                    node.command = [*node.command, '-p', 'image_reliable:=true']
            if node.name == 'sim_node' and self.jpeg_quality is not None:
                node.command = [*node.command, '-p', f'jpeg_quality:={self.jpeg_quality}']
            if node.name == 'sim_node' and not self.marker_mask:
                node.command = [*node.command, '-p', 'publish_marker_mask:=false']
            if self.hosts is not None:
                node.command = self.hosts.command(NODE_HOSTS[node.name], node.command)

    def link_counters(self) -> dict[str, dict[str, int]] | None:
        """Return the cables' counters (None without --hosts)."""
        return None if self.hosts is None else self.hosts.link_counters()

    def finish(self, out_dir: Path) -> None:
        """Write the cables' counters to out_dir/link.json (with --hosts), then close."""
        try:
            counters = self.link_counters()
            if counters is not None:
                write_text_atomic(out_dir / 'link.json', json.dumps(
                    {'condition': asdict(self.condition),
                     'described': self.condition.describe(),
                     'mtu_bytes': self.hosts.mtu_bytes if self.hosts else None,
                     'into_host': counters},
                    indent=2) + '\n')
        except (PipelineError, OSError) as err:
            print(f'run_pipeline: warning: link counters not written: {err}', file=sys.stderr)
        finally:
            self.close()

    def close(self) -> None:
        """Come back to this machine's namespace and delete the hosts; never raises."""
        if self._back is not None:
            try:
                self._back()
            except PipelineError as err:
                print(f'run_pipeline: warning: {err}', file=sys.stderr)
            self._back = None
        if self.hosts is not None:
            self.hosts.close()
