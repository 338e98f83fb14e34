"""
Run every benchmark of the project and print one table beside the targets and floors.

This is what `launch_scripts/run_bench [--quick] [--out FILE]` executes. Each section (tracker,
retrack, live graph, pipeline, sim, recorder, score, bag) runs in a child process of its own,
so that one section's ROS context, GL context or crash does not touch the next; the child
writes its raw figures as JSON, and this process builds the table and the JSON file:

- `figures`: every figure of the table as a flat {name: number} dict;
- `table`: the printed rows (figure, value, target, floor or baseline, ratio, target met);
- `sections`: the raw results of each section; `machine`: where the numbers come from.

The machine is shared and noisy: every figure has a floor or baseline measured in the same
run, compare the ratios. Performance is reported, never asserted: the exit code is 1 only
when a section could not run.
"""
from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass
import datetime
import json
import math
import os
from pathlib import Path
import platform
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from typing import Any, Callable

from bag_pkg.reader import BagReader
from bench_pkg import bag, live_graph, network, recorder, score, sim, tracker
from bench_pkg.report import bench_main, BenchError, require, text_table, write_json
from common_pkg.contract import (CAMERA_INFO_TOPIC, DIAGNOSTICS_TOPIC, IMAGE_TOPIC,
                                 TRACKER_POSE_TOPIC, TRUTH_MARKER_POSE_TOPIC)
from common_pkg.output_files import check_output
from diagnostic_msgs.msg import DiagnosticArray
import mujoco
from rclpy.serialization import deserialize_message
from validation_pkg.pipeline.pipeline_cli import child_env
from validation_pkg.scoring import score_bag, ScoreOptions

PROG = 'run_bench'
DEFAULT_OUT = Path('bench_results/bench.json')


@dataclass(frozen=True)
class Sizes:
    """How much work each section does."""

    tracker_frames: int
    retrack_copies: int
    live_count: int
    live_flat_out_count: int
    pipeline_duration_s: float
    sim_frames: int
    recorder_duration_s: float
    score_frames: int
    bag_frames: int
    section_timeout_s: float
    # Sim time of each run across virtual hosts (needs root); 0: the section is skipped.
    network_duration_s: float = 0.0


DEFAULT_SIZES = Sizes(tracker_frames=300, retrack_copies=2, live_count=300,
                      live_flat_out_count=300, pipeline_duration_s=10.0, sim_frames=150,
                      recorder_duration_s=10.0, score_frames=1500, bag_frames=300,
                      section_timeout_s=600.0, network_duration_s=10.0)
QUICK_SIZES = Sizes(tracker_frames=40, retrack_copies=1, live_count=60, live_flat_out_count=60,
                    pipeline_duration_s=3.0, sim_frames=30, recorder_duration_s=2.0,
                    score_frames=200, bag_frames=60, section_timeout_s=240.0)


# --- sections (each runs in a child process) --------------------------------------------


def section_tracker(sizes: Sizes, workdir: Path, domain_id: int) -> dict[str, Any]:
    """Time the tracker per frame and retrack_bag as a whole process."""
    return tracker.run_benchmark(sizes.tracker_frames, retrack_copies=sizes.retrack_copies)


def section_live(sizes: Sizes, workdir: Path, domain_id: int) -> dict[str, Any]:
    """Measure image-stamp-to-pose latency of tracker_node and a bare relay, 30 Hz and flat."""
    frames = live_graph.render_frames(60, workdir / 'frames.npz')
    out: dict[str, Any] = {}
    for rate_hz, count, label in ((30.0, sizes.live_count, '30hz'),
                                  (0.0, sizes.live_flat_out_count, 'flat_out')):
        for consumer in ('relay', 'tracker'):
            print(f'  live graph: {consumer} at {label} ({count} frames) ...', file=sys.stderr,
                  flush=True)
            res = live_graph.measure_live_graph(frames, consumer, rate_hz, count, domain_id)
            out[f'{consumer}_{label}'] = {**asdict(res), 'lost': res.lost}
    return out


_PUBLISHED_RE = re.compile(r'published (\d+) frames')
# recorder_node's final report: '  /topic  COUNT' or '  /topic  COUNT  (dropped D, lost in
# transport L)'
_RECORDED_RE = re.compile(r'^recorder_node:\s+(/\S+)\s+(\d+)'
                          r'(?:\s+\(dropped (\d+), lost in transport (\d+)\))?\s*$', re.MULTILINE)


def last_diagnostics(bag: Path) -> dict[str, dict[str, str]]:
    """Return the last key/values of every diagnostic status name recorded in a bag."""
    last: dict[str, dict[str, str]] = {}
    with BagReader(bag) as reader:
        if DIAGNOSTICS_TOPIC not in reader.topics:
            return last
        for msg in reader.messages([DIAGNOSTICS_TOPIC]):
            for status in deserialize_message(msg.data, DiagnosticArray).status:
                last[status.name] = {kv.key: kv.value for kv in status.values}
    return last


def camera_rate_hz(bag: Path) -> float:
    """Return the camera rate the recorder saw (camera info receive times), in Hz."""
    with BagReader(bag) as reader:
        t_ns = [m.log_time_ns for m in reader.messages([CAMERA_INFO_TOPIC])]
    if len(t_ns) < 2 or t_ns[-1] <= t_ns[0]:
        return float('nan')
    return (len(t_ns) - 1) / ((t_ns[-1] - t_ns[0]) / 1e9)


def pipeline_counts(out_dir: Path) -> dict[str, Any]:
    """Read a finished pipeline run: frames published, tracked, recorded, scored."""
    sim_log = (out_dir / 'logs' / 'sim_node.log').read_text(errors='replace')
    published = [int(n) for n in _PUBLISHED_RE.findall(sim_log)]
    rec_log = (out_dir / 'logs' / 'recorder_node.log').read_text(errors='replace')
    report = _RECORDED_RE.findall(rec_log)
    recorded = {topic: int(n) for topic, n, _, _ in report}
    rec_dropped = {topic: int(d or 0) for topic, _, d, _ in report}
    rec_lost = {topic: int(lost or 0) for topic, _, _, lost in report}
    bag = out_dir / 'bag'
    score_bag(bag, out_dir, ScoreOptions(plots=False, show_progress=False))
    frames = json.loads((out_dir / 'score.json').read_text())['frames']
    run = json.loads((out_dir / 'run.json').read_text())['outcome']
    diagnostics = last_diagnostics(bag)
    tracker = next((v for k, v in diagnostics.items() if k.startswith('tracker')), {})
    kinematics = next((v for k, v in diagnostics.items() if k.startswith('kinematics')), {})
    pub = published[-1] if published else float('nan')
    images = recorded.get(IMAGE_TOPIC, 0)
    tracked = recorded.get(TRACKER_POSE_TOPIC, 0)
    return {
        'published': pub, 'images_recorded': images, 'tracked': tracked,
        'truth_recorded': recorded.get(TRUTH_MARKER_POSE_TOPIC, 0),
        'matched': frames['matched'], 'images_lost': pub - images, 'untracked': pub - tracked,
        'truth_lost': pub - recorded.get(TRUTH_MARKER_POSE_TOPIC, 0),
        'images_dropped_in_recorder': rec_dropped.get(IMAGE_TOPIC, 0),
        'images_lost_in_transport': rec_lost.get(IMAGE_TOPIC, 0),
        'tracker_received_last_diag': float(tracker.get('received', 'nan')),
        'tracker_dropped_last_diag': float(tracker.get('dropped', 'nan')),
        'kinematics_psm_received_last_diag': float(kinematics.get('psm_received', 'nan')),
        'kinematics_published_last_diag': float(kinematics.get('published', 'nan')),
        'camera_rate_hz': camera_rate_hz(bag), 'wall_s': run['wall_time_s'],
        'completed': bool(run['completed']), 'recorded_per_topic': recorded,
        'score_frames': frames}


def section_pipeline(sizes: Sizes, workdir: Path, domain_id: int) -> dict[str, Any]:
    """Run the pipeline at 30 Hz and flat out; count frames published, tracked, recorded."""
    out: dict[str, Any] = {}
    for label, rtf in (('30hz', None), ('flat_out', 0.0)):
        run_dir = workdir / label
        cmd = [sys.executable, '-m', 'validation_pkg.pipeline.pipeline_cli', '--duration',
               str(sizes.pipeline_duration_s), '--out', str(run_dir), '--no-score', '--quiet',
               '--domain-id', str(domain_id), '--timeout', str(sizes.section_timeout_s / 2)]
        if rtf is not None:
            cmd += ['--real-time-factor', str(rtf)]
        print(f'  pipeline {label}: {sizes.pipeline_duration_s:g} s sim ...', file=sys.stderr,
              flush=True)
        proc = subprocess.run(cmd, capture_output=True, text=True,
                              timeout=sizes.section_timeout_s)
        if not (run_dir / 'run.json').exists():
            raise BenchError(f'pipeline {label} failed: {proc.stderr.strip()[-500:]}')
        out[label] = {**pipeline_counts(run_dir), 'returncode': proc.returncode}
    return out


def _gl_renderer() -> str:
    """Return the OpenGL renderer string MuJoCo renders with (e.g. llvmpipe)."""
    try:
        ctx = mujoco.GLContext(64, 64)
        ctx.make_current()
        # Here, not at the top: PyOpenGL picks its platform when imported, from the
        # PYOPENGL_PLATFORM that mujoco sets for MUJOCO_GL; only the sim section needs it.
        from OpenGL import GL
        renderer = GL.glGetString(GL.GL_RENDERER).decode()
        version = GL.glGetString(GL.GL_VERSION).decode()
        ctx.free()
        return f'{renderer}; {version}'
    except Exception as exc:  # noqa: BLE001 - informative only
        return f'unknown ({exc})'


def section_sim(sizes: Sizes, workdir: Path, domain_id: int) -> dict[str, Any]:
    """Time MuJoCo's render alone and sim_node's render + publish with a live reader."""
    sc = sim.scenario_at_size(640, 480)
    out: dict[str, Any] = {'gl_renderer': _gl_renderer()}
    print('  sim: render only ...', file=sys.stderr, flush=True)
    out['render_only'] = sim.bench_render(sc, sizes.sim_frames, naive=False)
    print('  sim: node render + publish, no reader ...', file=sys.stderr, flush=True)
    out['node_render_publish'] = sim.bench_node(sizes.sim_frames, 640, 480, None)
    print('  sim: node render + publish, live reader ...', file=sys.stderr, flush=True)
    out['node_render_publish_live_reader'] = sim.bench_node(sizes.sim_frames, 640, 480, 'live')
    print('  sim: stereo node render + publish, live reader ...', file=sys.stderr, flush=True)
    out['stereo_node_render_publish_live_reader'] = sim.bench_node(
        sizes.sim_frames, 640, 480, 'live', scenario=sim.STEREO_SCENARIO)
    return out


def section_recorder(sizes: Sizes, workdir: Path, domain_id: int) -> dict[str, Any]:
    """Run recorder_node at 30 Hz with images; loss, CPU share and MB/s beside BagWriter."""
    return recorder.run_recorder_benchmark(sizes.recorder_duration_s, 30.0, workdir=workdir,
                                           domain_id=domain_id)


def section_score(sizes: Sizes, workdir: Path, domain_id: int) -> dict[str, Any]:
    """Time score_bag per GB and per 10k frames beside reading the needed channels."""
    repeats = 1 if sizes is QUICK_SIZES else 3
    return score.run_benchmark(sizes.score_frames, 640, 480, repeats=repeats, workdir=workdir)


def section_bag(sizes: Sizes, workdir: Path, domain_id: int) -> dict[str, Any]:
    """Time bag_pkg's MCAP writer beside the mcap library's writer."""
    return bag.run_benchmark(sizes.bag_frames, workdir=workdir)


def section_network(sizes: Sizes, workdir: Path, domain_id: int) -> dict[str, Any]:
    """Run the pipeline across virtual hosts per link condition and image transport."""
    if sizes.network_duration_s <= 0.0:
        return {'not_measured': 'skipped by --quick (12 pipeline runs)'}
    return network.measure_network(workdir, duration_s=sizes.network_duration_s,
                                   timeout_s=sizes.section_timeout_s / 2)


SECTIONS: dict[str, Callable[[Sizes, Path, int], dict[str, Any]]] = {
    'tracker': section_tracker, 'live': section_live, 'pipeline': section_pipeline,
    'sim': section_sim, 'recorder': section_recorder, 'score': section_score,
    'bag': section_bag, 'network': section_network}


# --- figures and table -------------------------------------------------------------------


def _get(d: Any, *keys: str) -> float:
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return float('nan')
        d = d[k]
    try:
        return float(d)
    except (TypeError, ValueError):
        return float('nan')


def extract_figures(s: dict[str, Any]) -> dict[str, float]:
    """Return every figure of the table as a flat {name: number} dict from the sections."""
    t, lv, p, sim, rec, sc, bag = (s.get(k, {}) for k in
                                   ('tracker', 'live', 'pipeline', 'sim', 'recorder', 'score',
                                    'bag'))
    f: dict[str, float] = {
        'tracker_median_ms': _get(t, 'per_frame', 'fast', 'median_ms'),
        'tracker_p95_ms': _get(t, 'per_frame', 'fast', 'p95_ms'),
        'tracker_floor_median_ms': _get(t, 'per_frame', 'floor_hsv_threshold', 'median_ms'),
        'tracker_floor_p95_ms': _get(t, 'per_frame', 'floor_hsv_threshold', 'p95_ms'),
        'tracker_cold_median_ms': _get(t, 'per_frame', 'fast_cold', 'median_ms'),
        'tracker_paper_median_ms': _get(t, 'per_frame', 'paper', 'median_ms'),
        'retrack_fps': _get(t, 'retrack', 'retrack_fps_whole_process'),
        # the stereo tracker per pair and the mono tracker per frame, timed frame by frame
        'tracker_stereo_pair_median_ms': _get(t, 'stereo', 'stereo_per_pair', 'median_ms'),
        'tracker_stereo_mono_median_ms': _get(t, 'stereo', 'mono_per_frame', 'median_ms'),
        'retrack_floor_fps': _get(t, 'retrack', 'read_only_fps_whole_process'),
    }
    for label in ('30hz', 'flat_out'):
        for consumer in ('tracker', 'relay'):
            r = lv.get(f'{consumer}_{label}', {})
            f[f'live_{label}_{consumer}_latency_median_ms'] = _get(r, 'latency_median_ms')
            f[f'live_{label}_{consumer}_latency_p95_ms'] = _get(r, 'latency_p95_ms')
            f[f'live_{label}_{consumer}_published'] = _get(r, 'published')
            f[f'live_{label}_{consumer}_answered'] = _get(r, 'received')
            f[f'live_{label}_{consumer}_publish_rate_hz'] = _get(r, 'publish_rate_hz')
        r = p.get(label, {})
        for key in ('published', 'tracked', 'images_recorded', 'truth_recorded', 'matched',
                    'images_lost', 'untracked', 'truth_lost', 'images_dropped_in_recorder',
                    'images_lost_in_transport', 'tracker_dropped_last_diag', 'camera_rate_hz'):
            f[f'pipeline_{label}_{key}'] = _get(r, key)
    f.update({
        'sim_render_publish_fps': _get(sim, 'node_render_publish_live_reader', 'fps'),
        'sim_render_publish_no_reader_fps': _get(sim, 'node_render_publish', 'fps'),
        # pairs per second: both eyes and the left eye's mask rendered, both images published
        'sim_stereo_pairs_per_s': _get(sim, 'stereo_node_render_publish_live_reader', 'fps'),
        'sim_render_only_fps': _get(sim, 'render_only', 'fps'),
        'recorder_MBps': _get(rec, 'recorder_MBps'),
        'recorder_cpu_share': _get(rec, 'recorder_cpu_share'),
        'recorder_images_lost': _get(rec, 'lost', '/ECM/camera/image_raw'),
        'recorder_lost_total': (sum(float(v) for v in rec['lost'].values())
                                if isinstance(rec.get('lost'), dict) else float('nan')),
        'recorder_floor_MBps': _get(rec, 'floor_write_MBps'),
        'recorder_floor_cpu_share': _get(rec, 'floor_cpu_share_at_rate'),
        'score_GBps': _get(sc, 'score_bag_no_plots_gb_per_s'),
        'score_s_per_10k_frames': _get(sc, 'score_bag_no_plots_s_per_10k_frames'),
        'score_with_plots_s_per_10k_frames': _get(sc, 'score_bag_with_plots_s_per_10k_frames'),
        'score_floor_GBps': _get(sc, 'read_needed_channels_gb_per_s'),
        'score_floor_s_per_10k_frames': _get(sc, 'read_needed_channels_s_per_10k_frames'),
        'bag_write_MBps': _get(bag, 'write_zstd_MBps'),
        'bag_write_mcap_library_MBps': _get(bag, 'write_mcap_library_zstd_MBps'),
        'bag_read_small_GBps': _get(bag, 'read_small_GBps_of_bag'),
        'bag_read_all_GBps': _get(bag, 'read_all_GBps_of_bag'),
    })
    f.update(network.flat_figures(s.get('network', {})))
    return f


@dataclass
class Row:
    """One printed row: figure, value, target, floor or baseline, ratio, target met."""

    figure: str
    value: str
    target: str
    floor: str
    ratio: str
    met: bool | None

    def as_dict(self) -> dict[str, Any]:
        """Return the row as JSON-ready dict."""
        return dict(vars(self))


def _n(x: float, fmt: str = '.2f') -> str:
    return 'n/a' if not math.isfinite(x) else format(x, fmt)


def _ratio(a: float, b: float) -> str:
    return 'n/a' if not (math.isfinite(a) and math.isfinite(b)) or b == 0 else f'x{a / b:.2f}'


def _met(cond: bool, *values: float) -> bool | None:
    return None if not all(math.isfinite(v) for v in values) else bool(cond)


def build_rows(f: dict[str, float]) -> list[Row]:
    """Return the table rows, in the order of the performance targets (docs/performance.md)."""
    rows = [
        Row('tracker per frame, 640x480, 1 thread (median / p95 ms)',
            f'{_n(f["tracker_median_ms"], ".3f")} / {_n(f["tracker_p95_ms"], ".3f")}',
            'median <= 1.5 ms',
            f'HSV+threshold {_n(f["tracker_floor_median_ms"], ".3f")} / '
            f'{_n(f["tracker_floor_p95_ms"], ".3f")}',
            _ratio(f['tracker_median_ms'], f['tracker_floor_median_ms']),
            _met(f['tracker_median_ms'] <= 1.5, f['tracker_median_ms'])),
        Row('stereo tracker per pair (median ms; x the mono tracker per frame)',
            _n(f['tracker_stereo_pair_median_ms'], '.3f'), '<= 2x mono',
            f'mono per frame {_n(f["tracker_stereo_mono_median_ms"], ".3f")}',
            _ratio(f['tracker_stereo_pair_median_ms'], f['tracker_stereo_mono_median_ms']),
            _met(f['tracker_stereo_pair_median_ms'] <= 2.0 * f['tracker_stereo_mono_median_ms'],
                 f['tracker_stereo_pair_median_ms'], f['tracker_stereo_mono_median_ms'])),
        Row('retrack_bag, whole process (frames/s)', _n(f['retrack_fps'], '.0f'), '>= 300',
            f'read images only {_n(f["retrack_floor_fps"], ".0f")}',
            _ratio(f['retrack_fps'], f['retrack_floor_fps']),
            _met(f['retrack_fps'] >= 300, f['retrack_fps'])),
    ]
    for label, name in (('30hz', '30 Hz'), ('flat_out', 'flat out')):
        tk = f'live_{label}_tracker'
        rl = f'live_{label}_relay'
        rows.append(Row(
            f'latency stamp->pose, live, {name} (median / p95 ms)',
            f'{_n(f[tk + "_latency_median_ms"])} / {_n(f[tk + "_latency_p95_ms"])}',
            'p95 <= 10 ms' if label == '30hz' else 'reported',
            f'bare relay {_n(f[rl + "_latency_median_ms"])} / '
            f'{_n(f[rl + "_latency_p95_ms"])}',
            _ratio(f[tk + '_latency_p95_ms'], f[rl + '_latency_p95_ms']),
            _met(f[tk + '_latency_p95_ms'] <= 10.0, f[tk + '_latency_p95_ms'])
            if label == '30hz' else None))
        rows.append(Row(
            f'  live {name}: images answered / published',
            f'{_n(f[tk + "_answered"], ".0f")} / {_n(f[tk + "_published"], ".0f")} '
            f'at {_n(f[tk + "_publish_rate_hz"], ".0f")} Hz',
            'all' if label == '30hz' else 'counted',
            f'relay {_n(f[rl + "_answered"], ".0f")} / {_n(f[rl + "_published"], ".0f")} '
            f'at {_n(f[rl + "_publish_rate_hz"], ".0f")} Hz',
            _ratio(f[tk + '_answered'], f[tk + '_published']),
            _met(f[tk + '_answered'] >= f[tk + '_published'], f[tk + '_answered'])
            if label == '30hz' else None))
    for label, name in (('30hz', '30 Hz'), ('flat_out', 'flat out')):
        pp = f'pipeline_{label}'
        rows.append(Row(
            f'pipeline {name}: frames published / tracked / recorded',
            f'{_n(f[pp + "_published"], ".0f")} / {_n(f[pp + "_tracked"], ".0f")} / '
            f'{_n(f[pp + "_images_recorded"], ".0f")}',
            'nothing lost' if label == '30hz' else 'losses counted',
            f'camera {_n(f[pp + "_camera_rate_hz"], ".1f")} Hz; truth '
            f'{_n(f[pp + "_truth_recorded"], ".0f")}; images lost in transport '
            f'{_n(f[pp + "_images_lost_in_transport"], ".0f")}; tracker dropped '
            f'{_n(f[pp + "_tracker_dropped_last_diag"], ".0f")}',
            _ratio(f[pp + '_tracked'], f[pp + '_published']),
            _met(f[pp + '_untracked'] == 0 and f[pp + '_images_lost'] == 0
                 and f[pp + '_truth_lost'] == 0, f[pp + '_published'])
            if label == '30hz' else None))
    rows += [
        Row('sim_node render + publish, live reader (frames/s)',
            _n(f['sim_render_publish_fps'], '.1f'), '>= 20 (software GL)',
            f'render alone {_n(f["sim_render_only_fps"], ".1f")}; no reader '
            f'{_n(f["sim_render_publish_no_reader_fps"], ".1f")}',
            _ratio(f['sim_render_publish_fps'], f['sim_render_only_fps']),
            _met(f['sim_render_publish_fps'] >= 20, f['sim_render_publish_fps'])),
        Row('sim_node stereo render + publish, live reader (pairs/s)',
            _n(f['sim_stereo_pairs_per_s'], '.1f'), '>= 30 (software GL)',
            f'mono {_n(f["sim_render_publish_fps"], ".1f")} frames/s',
            _ratio(f['sim_stereo_pairs_per_s'], f['sim_render_publish_fps']),
            _met(f['sim_stereo_pairs_per_s'] >= 30, f['sim_stereo_pairs_per_s'])),
        Row('recorder at 30 Hz with images (MB/s, CPU share, lost)',
            f'{_n(f["recorder_MBps"], ".1f")} MB/s, {_n(100 * f["recorder_cpu_share"], ".0f")}'
            f' %, lost {_n(f["recorder_lost_total"], ".0f")}', 'zero loss',
            f'BagWriter alone {_n(f["recorder_floor_MBps"], ".0f")} MB/s, '
            f'{_n(100 * f["recorder_floor_cpu_share"], ".1f")} % at 30 Hz',
            _ratio(f['recorder_cpu_share'], f['recorder_floor_cpu_share']),
            _met(f['recorder_lost_total'] == 0, f['recorder_lost_total'])),
        Row('score_bag, no plots (GB of bag/s; s per 10k frames)',
            f'{_n(f["score_GBps"])}; {_n(f["score_s_per_10k_frames"])}', '>= 1 GB/s',
            f'read needed channels {_n(f["score_floor_GBps"])}; '
            f'{_n(f["score_floor_s_per_10k_frames"])}',
            _ratio(f['score_s_per_10k_frames'], f['score_floor_s_per_10k_frames']),
            _met(f['score_GBps'] >= 1.0, f['score_GBps'])),
        Row('bag_pkg MCAP write, zstd-1 (MB/s of messages)', _n(f['bag_write_MBps'], '.0f'),
            'reported',
            f'mcap library Writer, zstd-1 {_n(f["bag_write_mcap_library_MBps"], ".0f")}',
            _ratio(f['bag_write_MBps'], f['bag_write_mcap_library_MBps']), None),
    ]
    rows += [Row(*row) for row in network.table_rows(f)]
    return rows


def format_table(rows: list[Row]) -> str:
    """Return the rows as an aligned text table."""
    head = ('figure', 'value', 'target', 'floor or baseline (same run)', 'ratio', 'met')
    met = {True: 'yes', False: 'NO', None: ''}
    return text_table([(r.figure, r.value, r.target, r.floor, r.ratio, met[r.met])
                       for r in rows], head, rule=True)


# --- machine and orchestration -----------------------------------------------------------


def machine_info() -> dict[str, Any]:
    """Return what the numbers depend on: cores, CPU model, Python, date."""
    model = ''
    try:
        for line in Path('/proc/cpuinfo').read_text().splitlines():
            if line.startswith('model name'):
                model = line.split(':', 1)[1].strip()
                break
    except OSError:
        pass
    try:
        load = os.getloadavg()
    except OSError:
        load = (float('nan'),) * 3
    return {'nproc': len(os.sched_getaffinity(0)), 'cpu_model': model,
            'platform': platform.platform(), 'python': platform.python_version(),
            'loadavg_at_start': list(load),
            'date_utc': datetime.datetime.now(datetime.timezone.utc).strftime(
                '%Y-%m-%dT%H:%M:%SZ')}


def run_section_child(name: str, quick: bool, domain_id: int, workdir: Path,
                      env: dict[str, str], timeout_s: float) -> tuple[dict[str, Any], str]:
    """Run one section in a child process; return (its results, error message or '')."""
    result_file = workdir / f'{name}.json'
    cmd = [sys.executable, '-m', 'bench_pkg.run_bench', '--section', name,
           '--section-json', str(result_file), '--domain-id', str(domain_id),
           '--workdir', str(workdir / name)]
    if quick:
        cmd.append('--quick')
    # A session of its own: on a timeout the section and every process it started go.
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)
    lines: list[str] = []

    def relay_progress() -> None:
        for line in proc.stderr:
            lines.append(line.rstrip('\n'))
            if line.startswith('  '):  # the section's progress
                print(line, end='', file=sys.stderr, flush=True)

    reader = threading.Thread(target=relay_progress, daemon=True)
    reader.start()
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        return {}, f'timed out after {timeout_s:.0f} s'
    except KeyboardInterrupt:
        os.killpg(proc.pid, signal.SIGINT)
        proc.wait()
        raise
    finally:
        reader.join(timeout=5.0)
    if proc.returncode != 0 or not result_file.exists():
        last = [line for line in lines if line.strip()][-1:] or \
            [f'exit code {proc.returncode}']
        return {}, last[0]
    return json.loads(result_file.read_text()), ''


def default_domain_id() -> int:
    """
    Return a ROS domain of the run's own, derived from the process id (120..219).

    Outside the 1..100 that the test suite and run_pipeline pick from, since any other graph
    in the same domain on this machine (LOCALHOST discovery) would mix into the figures.
    """
    return 120 + os.getpid() % 100


def run_all(quick: bool, out: Path, sections: list[str], domain_id: int) -> int:
    """Run the sections, print the table, write the JSON; return the exit code."""
    sizes = QUICK_SIZES if quick else DEFAULT_SIZES
    env = child_env(domain_id)
    env['OMP_NUM_THREADS'] = env.get('OMP_NUM_THREADS', '1')
    start = time.monotonic()
    machine = machine_info()
    results: dict[str, Any] = {}
    errors: dict[str, str] = {}
    wall: dict[str, float] = {}
    with tempfile.TemporaryDirectory(prefix='run_bench_') as tmp:
        for name in sections:
            print(f'{PROG}: {name} ...', file=sys.stderr, flush=True)
            t0 = time.monotonic()
            # The network section is 12 pipeline runs of about 50 s each.
            res, err = run_section_child(name, quick, domain_id, Path(tmp), env,
                                         (sizes.section_timeout_s + 60) *
                                         (3 if name == 'network' else 1))
            wall[name] = time.monotonic() - t0
            if err:
                errors[name] = err
                print(f'{PROG}: {name} failed: {err}', file=sys.stderr, flush=True)
            results[name] = res
            print(f'{PROG}: {name} done in {wall[name]:.1f} s', file=sys.stderr, flush=True)
    if 'sim' in results:
        machine['gl_renderer'] = results['sim'].get('gl_renderer', '')
    figures = extract_figures(results)
    rows = build_rows(figures)
    total_s = time.monotonic() - start
    mode = 'quick' if quick else 'default'
    print(f'benchmarks ({mode}, {total_s:.0f} s): {machine["nproc"]} cores '
          f'{machine["cpu_model"]}, GL {machine.get("gl_renderer", "?")}, '
          f'{machine["date_utc"]}')
    print(format_table(rows))
    print('performance is reported, not asserted; compare ratios to the floors (shared '
          'machine)')
    doc = {'mode': mode, 'total_wall_s': total_s, 'machine': machine, 'sizes': vars(sizes),
           'figures': figures, 'table': [r.as_dict() for r in rows],
           'section_wall_s': wall, 'errors': errors, 'sections': results}
    try:
        write_json(out, doc)
    except OSError as exc:
        raise BenchError(f'cannot write {out}: {exc.strerror or exc}') from None
    print(f'{PROG}: wrote {out}', file=sys.stderr)
    if errors:
        raise BenchError(f'sections failed: {", ".join(errors)}')
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the command line parser."""
    p = argparse.ArgumentParser(
        prog=PROG, description='Run the benchmarks (tracker, retrack, live graph, pipeline, '
        'sim, recorder, scorer, bag), print one table beside the targets and floors and '
        'write the same as JSON.')
    p.add_argument('--quick', action='store_true',
                   help='small sizes: a smoke test of every figure (under ~2 minutes)')
    p.add_argument('--out', type=Path, default=DEFAULT_OUT, metavar='FILE',
                   help=f'JSON output, a new file (default: {DEFAULT_OUT})')
    p.add_argument('--force', action='store_true', help='replace an existing --out FILE')
    p.add_argument('--only', default='', metavar='A,B',
                   help=f'run only these sections (of {",".join(SECTIONS)})')
    p.add_argument('--domain-id', type=int, default=None,
                   help='ROS_DOMAIN_ID of the runs (default: one of its own in 120..219)')
    # internal: run one section in this process
    p.add_argument('--section', choices=sorted(SECTIONS), help=argparse.SUPPRESS)
    p.add_argument('--section-json', type=Path, help=argparse.SUPPRESS)
    p.add_argument('--workdir', type=Path, help=argparse.SUPPRESS)
    return p


def _run_section(args: argparse.Namespace, domain_id: int) -> int:
    """Run one section in this process (a child of run_all) and write its raw results."""
    sizes = QUICK_SIZES if args.quick else DEFAULT_SIZES
    workdir = args.workdir or Path(tempfile.mkdtemp(prefix='bench_section_'))
    workdir.mkdir(parents=True, exist_ok=True)
    try:
        res = SECTIONS[args.section](sizes, workdir, domain_id)
    except Exception as exc:  # noqa: BLE001 - reported as one line to the orchestrator
        print(f'{args.section}: {type(exc).__name__}: {exc}', file=sys.stderr)
        return 1
    write_json(args.section_json, res)
    return 0


def _run(args: argparse.Namespace) -> int:
    domain_id = args.domain_id if args.domain_id is not None else default_domain_id()
    require(0 <= domain_id <= 232, '--domain-id must be in 0..232')
    if args.section:
        return _run_section(args, domain_id)
    sections = [s for s in args.only.split(',') if s] or list(SECTIONS)
    unknown = [s for s in sections if s not in SECTIONS]
    require(not unknown, f'unknown section(s) {",".join(unknown)}; known: {",".join(SECTIONS)}')
    check_output(args.out, force=args.force)   # before minutes of benchmarks, not after
    return run_all(args.quick, args.out, sections, domain_id)


def main(argv: list[str] | None = None) -> int:
    """Entry point of run_bench; return the exit code."""
    return bench_main(build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())
