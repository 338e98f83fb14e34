"""
Smoke test of `launch_scripts/run_bench --quick`: every figure is measured and printed.

Performance is reported, not asserted: this checks that each figure of the benchmark table is
a number in the JSON and that the table is printed, never that a target is met (CI machines
are slow and shared).
"""
import json
import math
import os
from pathlib import Path
import signal
import subprocess

import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.slow, pytest.mark.ros]

# Every figure of the benchmark table (docs/performance.md), by its name in the JSON's `figures`.
REQUIRED_FIGURES = [
    'tracker_median_ms', 'tracker_p95_ms', 'tracker_floor_median_ms',
    'retrack_fps', 'retrack_floor_fps',
    'tracker_stereo_pair_median_ms', 'tracker_stereo_mono_median_ms',
    'live_30hz_tracker_latency_median_ms', 'live_30hz_tracker_latency_p95_ms',
    'live_30hz_relay_latency_median_ms', 'live_30hz_relay_latency_p95_ms',
    'pipeline_30hz_published', 'pipeline_30hz_tracked', 'pipeline_30hz_images_recorded',
    'pipeline_flat_out_published', 'pipeline_flat_out_tracked',
    'pipeline_flat_out_images_recorded',
    'sim_render_publish_fps', 'sim_render_only_fps', 'sim_stereo_pairs_per_s',
    'recorder_MBps', 'recorder_cpu_share', 'recorder_lost_total', 'recorder_floor_MBps',
    'score_GBps', 'score_s_per_10k_frames', 'score_floor_GBps',
]


@pytest.fixture(scope='module')
def quick_run(tmp_path_factory, module_ros_domain):
    # A module fixture runs before the per-test domain is set: without a domain of its own the
    # bench took the ambient one (150 when none), shared with a second suite running at once.
    out = tmp_path_factory.mktemp('bench') / 'bench.json'
    env = dict(os.environ)
    proc = subprocess.Popen(
        [str(ROOT / 'launch_scripts' / 'run_bench'), '--quick', '--out', str(out),
         '--domain-id', str(module_ros_domain)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=280)  # under pytest's 300 s per test
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)  # the bench and every process it started
        stdout, stderr = proc.communicate()
    return out, subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)


def test_run_bench_quick_exits_cleanly(quick_run):
    out, result = quick_run
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert out.exists()


def test_every_figure_is_a_number(quick_run):
    out, result = quick_run
    doc = json.loads(out.read_text())
    assert doc['mode'] == 'quick'
    assert not doc['errors'], doc['errors']
    figures = doc['figures']
    missing = [k for k in REQUIRED_FIGURES if k not in figures]
    assert not missing, missing
    bad = {k: figures[k] for k in REQUIRED_FIGURES
           if not isinstance(figures[k], (int, float)) or not math.isfinite(figures[k])}
    assert not bad, bad
    # The other figures (flat-out latencies, diagnostics) are numbers, or null when a run
    # had nothing to measure (e.g. no pose answered flat out).
    assert all(v is None or isinstance(v, (int, float)) for v in figures.values())
    assert doc['machine']['nproc'] >= 1 and doc['machine']['cpu_model'] is not None


def test_table_is_printed(quick_run):
    _, result = quick_run
    text = result.stdout
    assert 'floor or baseline' in text and 'target' in text
    for label in ('tracker per frame', 'retrack_bag', 'latency stamp->pose', 'pipeline 30 Hz',
                  'pipeline flat out', 'sim_node render + publish', 'recorder at 30 Hz',
                  'score_bag'):
        assert label in text, f'{label!r} row missing from the table:\n{text}'
