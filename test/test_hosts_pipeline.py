"""
The pipeline across virtual hosts: `run_pipeline --hosts` for 3 s of sim time, over UDP.

sim_node runs on host camera, tracker_node and kinematics_node on host tracker, recorder_node
(and run_pipeline's monitor) on host recorder: network namespaces on one bridge, with the
network Fast DDS profile (no shared memory) and discovery across the bridge. Checks that every
frame crossed the bridge and was tracked and recorded, and that the hosts are gone after the
run, also after a Ctrl-C. Needs root; without it the tests are reported as skipped with the
reason, never as passed.
"""
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from bag_pkg.reader import BagReader
from common_pkg.contract import (TRUTH_MARKER_MASK_COMPRESSED_TOPIC, TRUTH_MARKER_MASK_TOPIC,
                                 TRUTH_MARKER_POSE_TOPIC)
import pytest
from validation_pkg.pipeline.hosts import missing_requirements, NAME_PREFIX

ROOT = Path(__file__).resolve().parents[1]
DURATION_S = 3.0
IMAGE_BYTES = 640 * 480 * 3
# The tracker's image subscription keeps the last 5 (sensor-data QoS): on a starved machine
# its Python thread falls behind and the oldest are overwritten, network or not (measured:
# 90 of 90 tracked at load 7 on 2 cores, 84 of 90 at load 11); the recorder (depth 1000)
# and the reliable topics lose nothing. So every frame must arrive, 90 % be tracked, and
# every untracked frame be counted.
MIN_TRACKED = 0.9
# Raw images over UDP on 2 shared cores: a receiver that does not empty its socket in time
# loses datagrams there (counted by the kernel, RcvbufErrors), and a reliable image the
# camera has already replaced (last 5 kept) is gone (measured in 13 runs: 70 to 90 of 90
# recorded, 46393 socket-buffer drops on the recorder's host at 77).
MIN_RECORDED = 0.75

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(missing_requirements() is not None,
                       reason=f'not run: {missing_requirements()}'),
]


def _our_namespaces(pid: int) -> list[str]:
    listing = subprocess.run(['ip', 'netns', 'list'], capture_output=True, text=True,
                             timeout=10).stdout
    return [line.split()[0] for line in listing.splitlines()
            if line.startswith(f'{NAME_PREFIX}{pid}x')]


def _command(out: Path, duration_s: float) -> list[str]:
    return [sys.executable, '-m', 'validation_pkg.pipeline.pipeline_cli', '--hosts',
            '--duration', str(duration_s), '--out', str(out), '--timeout', '200', '--quiet',
            '--min-frames', str(MIN_TRACKED)]


@pytest.fixture(scope='module')
def hosts_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('hosts') / 'run'
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)
    proc = subprocess.Popen(_command(out, DURATION_S), cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            proc.communicate(timeout=60)
    return out, proc, stdout + stderr


def test_every_frame_crosses_the_bridge_tracked_and_recorded(hosts_run):
    out, proc, output = hosts_run
    assert proc.returncode == 0, output[-3000:]
    assert 'hosts camera, tracker, recorder on a bridge (clean link, MTU 1500)' in output
    run = json.loads((out / 'run.json').read_text())
    images = run['images']
    assert images['published'] == DURATION_S * 30
    assert images['recorded'] >= MIN_RECORDED * images['published']
    assert images['tracker_received'] >= MIN_TRACKED * images['published']
    assert images['unheard_by_tracker'] == images['published'] - images['tracker_received']
    score = json.loads((out / 'score.json').read_text())
    assert score['frames']['truth'] == images['published']
    assert score['frames']['matched'] == score['frames']['estimates']
    assert score['frames']['estimates'] >= MIN_TRACKED * images['published']
    # The images went over the cables (UDP through the bridge), not through shared memory:
    # each host's cable carried at least every image it received once; the camera's cable
    # carries far less (acknowledgements and the small topics: 0.1 to 11.6 MB, measured).
    link = json.loads((out / 'link.json').read_text())['into_host']
    for host, received in (('tracker', images['tracker_received']),
                           ('recorder', images['recorded'])):
        assert link[host]['sent_bytes'] >= received * IMAGE_BYTES
        assert link[host]['dropped'] == 0
        # Every image lost on the way is counted where it was lost: the host's socket buffer.
        assert received == images['published'] or link[host]['udp_receive_buffer_errors'] > 0
    assert link['camera']['sent_bytes'] < link['tracker']['sent_bytes'] / 5


def test_hosts_are_removed_after_the_run(hosts_run):
    _out, proc, _output = hosts_run
    assert _our_namespaces(proc.pid) == []


def test_ctrl_c_mid_run_removes_the_hosts(tmp_path):
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)
    proc = subprocess.Popen(_command(tmp_path / 'run', 60.0), cwd=ROOT, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(_our_namespaces(proc.pid)) < 4:
            time.sleep(0.2)
        assert len(_our_namespaces(proc.pid)) == 4, 'the hosts were never built'
        time.sleep(2.0)  # the nodes are starting on their hosts
        proc.send_signal(signal.SIGINT)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=30)
    assert proc.returncode == 130, stderr[-2000:]
    assert _our_namespaces(proc.pid) == []


def test_compressed_images_fit_a_100_mbit_link(tmp_path):
    # Raw images (221 Mbit/s) cannot cross a 100 Mbit/s cable; JPEG ones (about 6 Mbit/s)
    # arrive whole: every frame recorded (as CompressedImage) and tracked. The visibility mask
    # follows the camera (PNG, about 2 KB a frame; raw it is 74 Mbit/s of reliable mono8, with
    # which the recorder's cable overflowed: 86 of 90 images recorded), recorded for every
    # frame and read by the scorer.
    out = tmp_path / 'run'
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)
    result = subprocess.run([*_command(out, DURATION_S), '--image-transport', 'compressed',
                             '--link-rate', '100'], cwd=ROOT, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    images = json.loads((out / 'run.json').read_text())['images']
    assert images['published'] == DURATION_S * 30
    assert images['recorded'] == images['published']
    assert images['tracker_received'] >= MIN_TRACKED * images['published']
    with BagReader(out / 'bag') as reader:
        counts = {t: info.message_count for t, info in reader.topics.items()}
    assert counts[TRUTH_MARKER_MASK_COMPRESSED_TOPIC] == images['published']
    assert counts.get(TRUTH_MARKER_MASK_TOPIC, 0) == 0
    assert counts[TRUTH_MARKER_POSE_TOPIC] == images['published']
    score = json.loads((out / 'score.json').read_text())
    assert score['detection']['visibility_source'] == 'mask'
    assert score['detection']['frames']['total'] == images['published']
    link = json.loads((out / 'link.json').read_text())['into_host']
    # Measured: 27 KB a frame into the tracker host (2.5 MB for 90 frames), 38 KB into the
    # recorder's (images, PNG masks, truth: 5.7 MB for 150 frames), nothing dropped.
    assert link['tracker']['sent_bytes'] < images['published'] * IMAGE_BYTES / 10
    assert link['recorder']['sent_bytes'] < images['published'] * IMAGE_BYTES / 10
    assert link['tracker']['dropped'] == 0 and link['recorder']['dropped'] == 0
