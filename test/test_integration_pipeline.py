"""
The whole graph over real DDS, as separate processes, then the scorer on the recording.

Runs `run_pipeline` (sim, tracker, kinematics and recorder nodes, each its own process, in a
domain of their own) for 10 s of sim time on the default scenario, and checks what a user
relies on: nothing recorded is lost, truth and estimate exist for the frames, the scores, the
bag opens with the `rosbags` library, and every process exited cleanly.
"""
import json
import os
from pathlib import Path
import re
import subprocess
import sys

import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores

ROOT = Path(__file__).resolve().parents[1]
DURATION_S = 10.0


@pytest.fixture(scope='module')
def pipeline_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('pipeline') / 'run'
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)  # the pipeline picks a domain of its own
    result = subprocess.run(
        # --min-frames 0.5: the share of frames the tracker keeps up with is the machine's
        # load (two suites at once on 2 cores dropped 7 % from its latest-wins queue);
        # run_bench measures that. Here every frame must be accounted for instead.
        [sys.executable, '-m', 'validation_pkg.pipeline.pipeline_cli', '--duration',
         str(DURATION_S), '--out', str(out), '--timeout', '400', '--min-frames', '0.5'],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=480)
    return out, result


def _log(out: Path, node: str) -> str:
    return (out / 'logs' / f'{node}.log').read_text(errors='replace')


def test_pipeline_exits_cleanly(pipeline_run):
    out, result = pipeline_run
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    outcome = json.loads((out / 'run.json').read_text())['outcome']
    assert outcome['completed'] and not outcome['killed']
    assert outcome['exit_codes'] == {'recorder_node': 0, 'kinematics_node': 0,
                                     'tracker_node': 0, 'sim_node': 0}
    assert 'Table III' in result.stdout


def test_every_published_frame_is_recorded(pipeline_run):
    out, _ = pipeline_run
    published = [int(n) for n in re.findall(r'published (\d+) frames', _log(out, 'sim_node'))]
    assert published, 'sim_node did not report how many frames it published'
    published = published[-1]
    assert published >= DURATION_S * 30 * 0.99
    score = json.loads((out / 'score.json').read_text())
    recorded = score['frames']['images']
    # The recorder reports every image it did not record: dropped in its queue, or lost in
    # transport (a gap in the single publisher's sequence numbers; best effort may lose a
    # frame on a loaded machine). Its stop report has one line per topic with both.
    line = re.search(r'/ECM/camera/image_raw\s+\d+\s+\(dropped (\d+), lost in transport (\d+)\)',
                     _log(out, 'recorder_node'))
    reported = int(line.group(1)) + int(line.group(2)) if line else 0
    lost = published - recorded
    assert lost >= 0
    assert lost <= reported and lost <= 0.01 * published, (published, recorded, reported)


def test_truth_and_estimates_for_the_frames_and_scores(pipeline_run):
    out, _ = pipeline_run
    score = json.loads((out / 'score.json').read_text())
    frames = score['frames']
    # Measured (10 s, default scenario): 300 images, 300 truth, 300 estimates, 300 matched
    # on an idle machine; under two suites at once, 279 estimates and 21 frames the tracker
    # never processed (3 lost in transport, 18 dropped from its queue), each counted.
    assert frames['truth'] >= 0.99 * frames['images']
    assert frames['matched'] == frames['estimates']
    detection = score['detection']
    # Every frame the tracker processed gave an estimate; every other one it never saw or
    # dropped, and said so (its status is missing at that stamp): no frame in silence.
    assert detection['recall_percent'] == 100.0, detection
    assert detection['frames']['with_estimate'] + detection['not_processed'] == \
        detection['frames']['total'], detection
    assert detection['not_processed'] <= 0.5 * detection['frames']['total'], detection
    # Measured R^2: x 99.996, y 99.994, angle 99.998 %; the threshold is the lowest minus a
    # noise band of 0.044 (1 - R^2 up to 8x the measured). R^2 alone hides a bias of a pixel
    # on a 77 px spread, so the RMSE is held at 2x its measured value too (x 0.45 px, y 0.62 px,
    # angle 0.133 deg).
    for axis in ('x', 'y', 'angle'):
        assert score['r2_percent'][axis] >= 99.95, score['r2_percent']
    assert score['rmse']['x_px'] <= 0.9, score['rmse']
    assert score['rmse']['y_px'] <= 1.25, score['rmse']
    assert score['rmse']['angle_deg'] <= 0.27, score['rmse']
    for name in ('report.md',):
        assert (out / name).is_file()
    assert list(out.glob('*.png'))


def test_bag_opens_with_rosbags(pipeline_run):
    out, _ = pipeline_run
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(out / 'bag') as reader:
        counts = {}
        for connection, _, raw in reader.messages():
            store.deserialize_cdr(raw, connection.msgtype)
            counts[connection.topic] = counts.get(connection.topic, 0) + 1
        expected = {c.topic: c.msgcount for c in reader.connections}
    for topic in ('/ECM/camera/image_raw', '/ECM/camera/camera_info', '/PSM1/measured_js',
                  '/PSM1/truth/marker_pose', '/PSM1/tracker/marker_pose'):
        assert counts.get(topic, 0) > 0, topic
    assert counts == {t: n for t, n in expected.items() if n}
