"""The robustness matrix's pieces: targets, tables, figure, strips, params, CLI checks."""
import json
import math
from pathlib import Path
import subprocess
import sys
import threading
import time

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
from common_pkg.contract import TRACKER_STATUS_TOPIC
import cv2
import numpy as np
import pytest
from sim_pkg.model_files import scenario_names, scenario_path
from tracker_pkg.cdr_messages import diagnostic_status_cdr
from tracker_pkg.estimate_messages import LEVELS, STATUS_KEYS, STATUS_NAME
from tracker_pkg.node_config import load_params_file, node_config_from_values
from validation_pkg.matrix import matrix_cli
from validation_pkg.matrix.figure import FAIL_RGB, NEUTRAL_RGB, PASS_RGB, write_matrix_figure
from validation_pkg.matrix.runner import (Children, discover_scenarios, live_method,
                                          MatrixInterrupted, quick_scenarios, write_tracker_params)
from validation_pkg.matrix.strips import crop_box, write_strip
from validation_pkg.matrix.table import (cell_from_scores, failed_cell, matrix_json,
                                         matrix_markdown, METRICS)
from validation_pkg.scoring.evaluate import ScoreOptions
from validation_pkg.scoring.score import score_bag
from validation_pkg.scoring.synthetic import make_series, SyntheticSpec, write_synthetic_bag
import yaml


def _scores(**over):
    s = {'r2_percent': {'x': 100.0, 'y': 99.99, 'angle': 100.0},
         'rmse': {'position_px': 0.6, 'angle_deg': 0.1},
         'detection': {'precision_percent': 100.0, 'recall_percent': 100.0,
                       'false_detections_hidden': 0, 'flips': 0,
                       'visibility_source': 'mask'},
         'frames': {'truth': 300}}
    for key, value in over.items():
        group, _, name = key.partition('__')
        s[group][name] = value
    return s


def test_a_clean_cell_passes_and_each_target_fails_on_its_own():
    assert cell_from_scores('suture', 'fast', 'live', _scores()).passed
    cases = {'r2_percent__x': (97.99, 'r2_x'), 'r2_percent__angle': (50.0, 'r2_angle'),
             'rmse__position_px': (2.01, 'rmse_px'),
             'detection__recall_percent': (98.9, 'recall'),
             'detection__false_detections_hidden': (1, 'false_hidden'),
             'detection__flips': (2, 'flips')}
    for key, (value, metric) in cases.items():
        cell = cell_from_scores('s', 'fast', 'live', _scores(**{key: value}))
        assert not cell.passed and cell.failing() == [metric], key
    # At the limits: pass.
    edge = cell_from_scores('s', 'fast', 'live', _scores(r2_percent__y=98.0,
                                                         rmse__position_px=2.0,
                                                         detection__recall_percent=99.0))
    assert edge.passed
    # RMSE in degrees and precision are shown, not judged.
    loose = cell_from_scores('s', 'fast', 'live', _scores(rmse__angle_deg=40.0,
                                                          detection__precision_percent=3.0))
    assert loose.passed


def test_undefined_values_and_failed_runs_fail():
    nan_cell = cell_from_scores('s', 'paper', 'retrack', _scores(r2_percent__angle=None))
    assert math.isnan(nan_cell.values['r2_angle']) and nan_cell.failing() == ['r2_angle']
    err = failed_cell('s', 'fast', 'live', 'run_pipeline exit 1: boom')
    assert not err.passed and set(err.failing()) == {m.key for m in METRICS if m.passes}


def test_matrix_markdown_and_json():
    cells = [cell_from_scores('suture', 'fast', 'live', _scores()),
             cell_from_scores('hard', 'paper', 'retrack', _scores(detection__flips=7)),
             failed_cell('robust_x', 'fast', 'live', 'run_pipeline exit 1: boom')]
    cells[1].strip = 'strips/hard_paper.png'
    settings = {'command': 'run_matrix --quick', 'duration_s': 4.0, 'live_method': 'fast'}
    md = matrix_markdown(cells, settings)
    rows = [ln for ln in md.splitlines() if ln.startswith('| ')]
    assert len(rows) == 4                                 # header and one row per cell
    assert rows[1].startswith('| suture | fast (live) | 100.00 | 99.99 | 100.00 | 0.60 |')
    assert rows[1].endswith('| yes |')
    assert '| **7** | no |' in rows[2]
    assert 'robust_x / fast: run_pipeline exit 1: boom' in md
    assert '![hard paper](strips/hard_paper.png)' in md
    data = json.loads(json.dumps(matrix_json(cells, settings), default=str))
    assert (data['passed'], data['total']) == (1, 3)
    assert data['cells'][1]['failing'] == ['flips']
    assert data['targets']['recall'] == '>= 99'


def test_the_figure_is_written(tmp_path: Path):
    cells = [cell_from_scores('suture', 'fast', 'live', _scores()),
             cell_from_scores('suture', 'paper', 'retrack', _scores(rmse__position_px=10.4))]
    path = write_matrix_figure(tmp_path / 'matrix.png', cells, 'title')
    rgb = cv2.cvtColor(cv2.imread(str(path)), cv2.COLOR_BGR2RGB).astype(int)
    assert rgb.shape[1] > rgb.shape[0]

    def pixels(colour):
        return int(np.all(np.abs(rgb - np.round(np.asarray(colour) * 255)) <= 2, axis=2).sum())

    # 13 passing cells (green), the failing RMSE (red), 6 not judged (grey).
    assert pixels(PASS_RGB) > 10 * pixels(FAIL_RGB) > 0
    assert pixels(NEUTRAL_RGB) > 0


def test_crop_box_holds_both_points_in_4_to_3():
    x0, y0, w, h = crop_box([np.array([300.0, 200.0]), np.array([330.0, 210.0])], (640, 480))
    assert (w, h) == (200, 150)
    assert x0 <= 300 - 60 and x0 + w >= 330 + 60 and y0 <= 200 and y0 + h >= 210
    far = crop_box([np.array([10.0, 10.0]), np.array([630.0, 470.0])], (640, 480))
    assert far == (0, 0, 640, 480)
    assert crop_box([np.array([np.nan, np.nan])], (640, 480)) == (0, 0, 640, 480)
    edge = crop_box([np.array([5.0, 5.0])], (640, 480))
    assert edge[:2] == (0, 0)


def test_a_strip_holds_one_tile_per_frame(tmp_path: Path):
    bag = tmp_path / 'bag'
    write_synthetic_bag(bag, SyntheticSpec(frames=30, pixel_offset_px=(15.0, 0.0),
                                           image_payload_size=(64, 48)))
    d = score_bag(bag, None, ScoreOptions(plots=False, show_progress=False)).evaluation.detections
    path = write_strip(tmp_path / 'strips' / 's_fast.png', bag, d, [3, 10, 20])
    img = cv2.imread(str(path))
    assert img.shape[1] == 3 * (320 + 2)


def test_retrack_params_carry_the_band_range_and_the_method(tmp_path: Path):
    data = yaml.safe_load(scenario_path('suture').read_text())
    data['instrument']['band_rgb'] = [0.8, 0.05, 0.05]
    red = tmp_path / 'red.yaml'
    red.write_text(yaml.safe_dump(data))
    path = write_tracker_params(tmp_path / 'tracker_paper.yaml', str(red), 'paper')
    cfg = node_config_from_values(load_params_file(str(path))).tracker
    assert cfg.method == 'paper'
    assert (cfg.band_hsv.h_min, cfg.band_hsv.h_max, cfg.band_hsv.s_min) == (168, 12, 143)
    green = write_tracker_params(tmp_path / 'tracker_fast.yaml', 'suture', 'fast')
    assert load_params_file(str(green)) == {'method': 'fast'}


def test_scenarios_are_discovered_by_name():
    found = discover_scenarios()
    names = scenario_names()
    assert found[0] == 'suture'
    assert set(found[1:]) == {n for n in names if n.startswith('robust_') or n == 'hard'}
    if 'hard' in names:
        assert found[-1] == 'hard'
    assert quick_scenarios()[0] == 'suture' and len(quick_scenarios()) <= 2
    assert live_method(['paper', 'fast']) == 'fast' and live_method(['paper']) == 'paper'


@pytest.mark.parametrize('argv, words', [
    (['--methods', 'fast,slow'], '--methods: slow'),
    (['--scenarios', 'suture,no_such_scenario'], "unknown scenario 'no_such_scenario'"),
    (['--jobs', '0'], '--jobs 0'),
    (['--duration', '0'], '--duration 0'),
])
def test_bad_arguments_are_one_line_before_anything_runs(tmp_path: Path, capsys, argv, words):
    code = matrix_cli.main([*argv, '--out', str(tmp_path / 'm')])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1
    assert err[0].startswith('run_matrix: error: ') and words in err[0]
    assert not (tmp_path / 'm' / 'runs').exists()


def test_an_existing_matrix_is_not_overwritten(tmp_path: Path, capsys):
    (tmp_path / 'm').mkdir()
    (tmp_path / 'm' / 'matrix.json').write_text('{}')
    assert matrix_cli.main(['--out', str(tmp_path / 'm')]) == 1
    assert 'holds a matrix already' in capsys.readouterr().err


def test_stop_all_sends_sigint_to_the_children(tmp_path: Path):
    script = ('import signal, sys, time\n'
              'def stop(*_):\n'
              f'    open({str(tmp_path / "got")!r}, "w").write("SIGINT")\n'
              '    sys.exit(130)\n'
              'signal.signal(signal.SIGINT, stop)\n'
              f'open({str(tmp_path / "ready")!r}, "w").close()\n'
              'time.sleep(60)\n')
    children = Children()
    outcome = []

    def run():
        try:
            outcome.append(children.run([sys.executable, '-c', script], tmp_path / 'log'))
        except MatrixInterrupted:
            outcome.append('interrupted')

    thread = threading.Thread(target=run)
    thread.start()
    deadline = time.monotonic() + 20
    while not (tmp_path / 'ready').exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    children.stop_all()
    thread.join(timeout=30)
    assert outcome == ['interrupted']
    assert (tmp_path / 'got').read_text() == 'SIGINT'
    with pytest.raises(MatrixInterrupted):
        children.run([sys.executable, '-c', 'pass'], tmp_path / 'log2')


def test_help_runs():
    out = subprocess.run([sys.executable, '-m', 'validation_pkg.matrix.matrix_cli', '--help'],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and '--scenarios' in out.stdout and '--jobs' in out.stdout


def test_not_processed_is_its_own_column_reported_not_judged():
    cell = cell_from_scores('suture', 'fast', 'live', _scores(detection__not_processed=22))
    assert cell.values['not_processed'] == 22.0 and cell.passed
    assert cell.verdicts()['not_processed'] is None
    old = cell_from_scores('suture', 'fast', 'live', _scores())   # no status topic
    assert math.isnan(old.values['not_processed']) and old.passed
    md = matrix_markdown([cell, old], {'command': 'run_matrix'})
    rows = [ln for ln in md.splitlines() if ln.startswith('| ')]
    assert '| not processed |' in rows[0]
    assert '| 100.0 | 22 | 0 | 0 | yes |' in rows[1]
    assert '| 100.0 | n/a | 0 | 0 | yes |' in rows[2]
    assert "Recall is the method's, over the frames the tracker processed" in md
    assert 'not_processed' not in matrix_json([cell], {})['targets']


def _status_copy(plain: Path, out: Path, spec: SyntheticSpec, unprocessed: set[int]) -> None:
    """Copy a synthetic bag with a tracker status per frame but the unprocessed ones."""
    t_ns = make_series(spec).t_ns.tolist()
    with BagReader(plain) as reader, BagWriter(out) as writer:
        for name, info in reader.topics.items():
            writer.add_topic(name, info.msg_type, info.offered_qos_profiles or None)
        writer.add_topic(TRACKER_STATUS_TOPIC, 'diagnostic_msgs/msg/DiagnosticStatus')
        for msg in reader.messages():
            writer.write(msg.topic, msg.data, msg.log_time_ns, msg.publish_time_ns)
        for i, t in enumerate(t_ns):
            if i not in unprocessed:
                values = [str(t), 'tracked', '1.0000', '1', ''] + ['nan'] * 13 + ['1', '0']
                writer.write(TRACKER_STATUS_TOPIC,
                             diagnostic_status_cdr(LEVELS['tracked'], STATUS_NAME, 'tracked',
                                                   'PSM1', list(zip(STATUS_KEYS, values))),
                             t, t)


def test_rescore_scores_the_recordings_again_and_rewrites_the_matrix(tmp_path: Path, capsys):
    out = tmp_path / 'm'
    sdir = out / 'runs' / 's'
    live = SyntheticSpec(frames=40, lost_frames=[5, 6, 7], mask_visible_fraction=[1.0] * 40)
    write_synthetic_bag(tmp_path / 'plain', live)
    (sdir / 'live').mkdir(parents=True)
    _status_copy(tmp_path / 'plain', sdir / 'live' / 'bag', live, {5, 6, 7})
    # The retracked bag: every estimate 15 px off (recall 0: a strip is written).
    write_synthetic_bag(sdir / 'retrack_paper', SyntheticSpec(
        frames=40, pixel_offset_px=(15.0, 0.0), mask_visible_fraction=[1.0] * 40))
    settings = {'command': 'run_matrix --out m', 'scenarios': ['s'],
                'methods': ['fast', 'paper'], 'live_method': 'fast', 'duration_s': 1.3,
                'jobs': 2, 'wall_s': 521.0}
    (out / 'matrix.json').write_text(json.dumps({'settings': settings, 'cells': [
        {'scenario': 's', 'method': 'fast', 'wall_s': 40.0},
        {'scenario': 's', 'method': 'paper', 'wall_s': 9.0}]}))
    (out / 'strips').mkdir()
    (out / 'strips' / 's_fast.png').write_bytes(b'old')      # the live cell passes now
    assert matrix_cli.main(['--rescore', str(out), '--quiet']) == 0
    assert 'rescored 2 cells' in capsys.readouterr().out
    data = json.loads((out / 'matrix.json').read_text())
    fast, paper = data['cells']
    assert fast['values']['not_processed'] == 3 and fast['values']['recall'] == 100.0
    assert fast['passed'] and fast['wall_s'] == 40.0
    assert paper['values']['not_processed'] is None
    assert {'rmse_px', 'recall'} <= set(paper['failing']) and not paper['passed']
    assert data['settings']['wall_s'] == 521.0 and data['settings']['jobs'] == 2
    assert data['settings']['rescore_command'].startswith('run_matrix --rescore')
    assert not (out / 'strips' / 's_fast.png').exists()
    assert (out / 'strips' / 's_paper.png').is_file() and (out / 'matrix.png').is_file()
    assert (sdir / 'score_fast' / 'score.json').is_file()
    md = (out / 'matrix.md').read_text()
    assert '521 s of wall time' in md and 'Rescored from its recordings' in md


@pytest.mark.parametrize('argv, words', [
    (['--out', 'x'], 'drop --out'),
    (['--methods', 'fast'], 'drop --methods'),
    ([], 'no such file'),
])
def test_rescore_errors_are_one_line(tmp_path: Path, capsys, argv, words):
    code = matrix_cli.main(['--rescore', str(tmp_path), *argv])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and len(err) == 1
    assert err[0].startswith('run_matrix: error: ') and words in err[0]
