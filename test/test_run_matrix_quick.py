"""
`launch_scripts/run_matrix --quick` on two scenarios: the matrix, its figure and strips.

Two scenarios (the baseline and the sensor-noise one), both methods, 2 s each, two pipelines
at a time: the baseline's live fast row must meet its targets as the full run does (R^2 at
least 99.9 on x, y and angle on these 60 frames, no false detection on hidden frames, no
flip), and every cell that misses a target has its strip.
"""
import json
import os
from pathlib import Path
import subprocess

import cv2
import pytest

ROOT = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.slow, pytest.mark.ros]


@pytest.fixture(scope='module')
def matrix(tmp_path_factory):
    out = tmp_path_factory.mktemp('matrix') / 'm'
    proc = subprocess.run(
        [str(ROOT / 'launch_scripts' / 'run_matrix'), '--quick', '--scenarios',
         'suture,robust_noise', '--duration', '2', '--jobs', '2', '--out', str(out)],
        capture_output=True, text=True, timeout=300, env=dict(os.environ))
    return proc, out


def test_the_matrix_runs_and_writes_its_outputs(matrix):
    proc, out = matrix
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert 'run_matrix: suture: live pipeline, fast method' in proc.stderr
    assert '2/2 scenarios done' in proc.stderr
    data = json.loads((out / 'matrix.json').read_text())
    cells = {(c['scenario'], c['method']): c for c in data['cells']}
    assert set(cells) == {('suture', 'fast'), ('suture', 'paper'), ('robust_noise', 'fast'),
                          ('robust_noise', 'paper')}
    assert cells[('suture', 'fast')]['source'] == 'live'
    assert cells[('suture', 'paper')]['source'] == 'retrack'
    md = (out / 'matrix.md').read_text()
    assert md.count('| suture |') == 2 and md.count('| robust_noise |') == 2
    assert cv2.imread(str(out / 'matrix.png')) is not None
    for cell in data['cells']:
        assert cell['error'] is None, cell
        if not cell['passed']:
            assert cv2.imread(str(out / cell['strip'])) is not None, cell


def test_the_baseline_row_holds(matrix):
    _, out = matrix
    data = json.loads((out / 'matrix.json').read_text())
    base = next(c for c in data['cells'] if c['scenario'] == 'suture' and c['method'] == 'fast')
    v = base['values']
    # Measured on 2 s: 100.00 / 99.96 / 99.99.
    assert min(v['r2_x'], v['r2_y'], v['r2_angle']) >= 99.9
    assert v['false_hidden'] == 0 and v['flips'] == 0
    assert base['visibility_source'] in ('mask', 'projection')
