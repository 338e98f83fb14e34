"""The recorder benchmark runs end to end (short, at a low rate); figures reported, not timed."""
import os

from bench_pkg.recorder import format_table, group_cpu_s, run_recorder_benchmark
import pytest

pytestmark = pytest.mark.ros


def test_short_recorder_benchmark_reports_every_figure(tmp_path):
    before = dict(os.environ)
    results = run_recorder_benchmark(duration_s=1.0, rate_hz=10.0, width=64, height=48,
                                     workdir=tmp_path)
    assert dict(os.environ) == before   # the Fast DDS profile was for the run only
    assert results['frames'] == 10
    assert set(results['published'].values()) == {10}
    for topic, count in results['recorded'].items():
        assert 0 <= count <= 10 and results['lost'][topic] == 10 - count
    # Reliable topics are never lost, whatever the machine's load.
    assert results['recorded']['/PSM1/truth/marker_pose'] == 10
    assert results['recorder_cpu_share'] > 0 and results['floor_write_MBps'] > 0
    assert 'recorder CPU share' in format_table(results)
    assert list(tmp_path.iterdir()) == []


def test_group_cpu_counts_this_process():
    assert group_cpu_s(os.getpgrp()) > 0
