"""
The simulator under a stalled consumer for over a minute of sim time: nothing blocks or grows.

A reader process subscribes to every topic of sim_node and never takes a message; the node
runs 65 s of sim time (1950 frames) as fast as it can. It must publish every frame, its
per-frame publish must stay cheap beside its render (a publisher waiting on the stalled reader
would spend its time there), and its memory must not grow past the warm-up (a queue without
bound would grow by a frame per period). Counts and a ratio of two times taken by the same
process, not a wall-clock rate: the real-time rate under a stalled reader is a benchmark
(`bench_sim --stalled-only --real-time-factor 1 --frames 1950 --width 320 --height 240`:
30.0 frames/s on an idle machine).
"""
import json
import os
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]
FRAMES = 65 * 30


def test_sim_publishes_everything_with_flat_memory_under_a_stalled_reader(tmp_path):
    out = tmp_path / 'stalled.json'
    result = subprocess.run(
        [sys.executable, '-m', 'bench_pkg.sim', '--stalled-only', '--frames', str(FRAMES),
         '--width', '320', '--height', '240', '--json', str(out)],
        env=dict(os.environ), capture_output=True, text=True, timeout=240)
    assert result.returncode == 0, result.stderr[-3000:]
    run = json.loads(out.read_text())['node_render_publish_stalled_reader']
    assert run['frames'] == FRAMES
    # Measured 0.76 ms publish against 2.67 ms render per frame (ratio 0.29, both slowed
    # alike by a loaded machine); a publisher waiting on the reader would pass the render.
    assert run['publish_ms_mean'] < run['render_ms_mean'], run
    # Each 320x240 frame is 230 KB: an unbounded queue would have grown by ~440 MB. Measured
    # growth 2.4 MB over 900 frames; 25 MB allows for allocator noise, 10x the measured.
    growth_mb = run['rss_mb_end'] - run['rss_mb_start']
    assert growth_mb < 25.0, run
