"""
The simulator under a stalled consumer for over a minute: it keeps its rate, memory is flat.

A reader process subscribes to every topic of sim_node and never takes a message; the node
runs at real time (the default cap) for 65 s of sim time. Its rate must hold and its memory
must not grow past the warm-up (a queue without bound would grow by a frame per period).
"""
import json
import os
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]
DURATION_S = 65.0


def test_sim_keeps_its_rate_and_memory_under_a_stalled_reader(tmp_path):
    out = tmp_path / 'stalled.json'
    frames = int(DURATION_S * 30)
    result = subprocess.run(
        [sys.executable, '-m', 'bench_pkg.sim', '--stalled-only', '--frames', str(frames),
         '--width', '320', '--height', '240', '--real-time-factor', '1', '--json', str(out)],
        env=dict(os.environ), capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stderr[-3000:]
    run = json.loads(out.read_text())['node_render_publish_stalled_reader']
    assert run['frames'] == frames
    # Real time: 30 frames per second of wall time, within what a shared machine allows.
    assert run['fps'] >= 27.0, run
    # Each 320x240 frame is 230 KB: an unbounded queue would have grown by ~450 MB.
    growth_mb = run['rss_mb_end'] - run['rss_mb_start']
    assert growth_mb < 25.0, run
