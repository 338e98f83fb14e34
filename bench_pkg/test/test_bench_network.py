"""bench_network's targets: each row's verdict from the figures (no pipeline run here)."""
import math

from bench_pkg.network import CONDITIONS, flat_figures, MTU1500_RUN, table_rows


def _run(published, tracked, recorded, p95_ms, reliable_lost=0, link_drops=0, warned=False):
    return {'published': published, 'tracked': tracked, 'images_recorded': recorded,
            'reliable_lost': reliable_lost, 'latency_median_ms': p95_ms / 2,
            'latency_p95_ms': p95_ms, 'tracker_link_mbit_s': 220.0,
            'link_dropped_packets': link_drops, 'socket_dropped_datagrams': 0,
            'warnings': ['lost'] if warned else []}


def _verdicts(res):
    return {row[0].split(' (')[0]: row[5] for row in table_rows(flat_figures(res))}


def test_targets_of_each_condition():
    res = {
        'raw_one_host': _run(300, 300, 300, 20.0),
        'raw_clean': _run(300, 300, 300, 24.0),               # within 5 ms: met
        MTU1500_RUN: _run(300, 280, 290, 300.0),             # reported, no verdict
        'raw_loss_0.1': _run(300, 299, 300, 30.0),            # 0.33 % lost > 0.1 %: not met
        'raw_loss_1': _run(300, 298, 297, 30.0),              # 1 % lost: met
        'raw_cap_100mbit': _run(300, 120, 100, 900.0, link_drops=5000, warned=True),
        'compressed_one_host': _run(300, 300, 300, 20.0),
        'compressed_clean': _run(300, 300, 300, 40.0),        # no latency target: met
        'compressed_loss_1': _run(300, 300, 300, 25.0, reliable_lost=1),  # a joint state
        'compressed_cap_100mbit': _run(300, 300, 300, 25.0),
    }
    capped_lossy = dict(res, compressed_cap_100mbit=_run(300, 300, 300, 25.0, reliable_lost=3))
    v = _verdicts(res)
    assert v['network raw, clean link'] is True
    assert v['network raw, clean link, MTU 1500'] is None
    assert v['network raw, 0.1 % loss'] is False
    assert v['network raw, 1 % loss'] is True
    assert v['network raw, 100 Mbit/s cap'] is True
    assert v['network compressed, clean link'] is True
    assert v['network compressed, 1 % loss'] is False
    assert v['network compressed, 100 Mbit/s cap'] is True
    # the capped compressed run must also deliver every truth and joint state
    assert _verdicts(capped_lossy)['network compressed, 100 Mbit/s cap'] is False
    # Not run (no netem, or not measured at all): no verdict.
    assert v['network raw, 1 ms +- 0.5 ms delay'] is None
    assert v['network compressed, 0.1 % loss'] is None


def test_raw_clean_latency_target_is_against_one_host():
    res = {'raw_one_host': _run(300, 300, 300, 20.0), 'raw_clean': _run(300, 300, 300, 25.5)}
    assert _verdicts(res)['network raw, clean link'] is False


def test_flat_figures_cover_every_run():
    f = flat_figures({})
    # one host and every condition per transport, and the raw clean link at MTU 1500
    assert len(f) == (2 * (1 + len(CONDITIONS)) + 1) * 11
    assert all(math.isnan(v) for v in f.values())
