"""
The stereo pipeline over real DDS: both eyes to the tracker, paired, triangulated, scored in 3D.

Runs `run_pipeline --scenario suture_stereo` for 4 s of sim time (sim, tracker in stereo mode,
kinematics with the truth in the left eye's frame, recorder: separate processes in a domain of
their own) and checks the 3D scores and the tracker's pairing counters.
"""
import json
import os
from pathlib import Path
import re
import subprocess
import sys

from bag_pkg.reader import BagReader
from common_pkg.contract import (DIAGNOSTICS_TOPIC, LEFT_IMAGE_TOPIC, LEFT_OPTICAL_FRAME,
                                 RIGHT_IMAGE_TOPIC, TRACKER_POSE_TOPIC)
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
import pytest
from rclpy.serialization import deserialize_message

ROOT = Path(__file__).resolve().parents[1]
DURATION_S = 4.0
# Matched frames over published: measured 117 and 111 of 120 in two runs at a load average of
# 7-10 on the 2 shared cores (pairs dropped in the tracker's queue, and images of a pair lost
# in transport: the recorder missed 5 of them in the second run too); 0.85 leaves room.
MIN_MATCHED = 0.85

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def stereo_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('stereo') / 'run'
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)  # the pipeline picks a domain of its own
    result = subprocess.run(
        [sys.executable, '-m', 'validation_pkg.pipeline.pipeline_cli', '--scenario',
         'suture_stereo', '--duration', str(DURATION_S), '--out', str(out), '--timeout', '300',
         '--min-frames', str(MIN_MATCHED)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=400)
    return out, result


def test_stereo_run_exits_cleanly(stereo_run):
    out, result = stereo_run
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    outcome = json.loads((out / 'run.json').read_text())['outcome']
    assert outcome['completed'] and not outcome['killed']


def test_stereo_estimates_are_3d_in_the_left_frame(stereo_run):
    out, _ = stereo_run
    score = json.loads((out / 'score.json').read_text())
    frames = score['frames']
    assert frames['truth'] >= 0.99 * DURATION_S * 30
    assert frames['matched'] >= MIN_MATCHED * frames['truth']
    b = score['position_3d']
    assert b['orientation'] == 'shaft_axis'
    # Measured: 3D RMSE 0.62 mm (p95 1.26, max 1.68), axis RMSE 0.85 deg, none flipped;
    # thresholds 2x. The mono tracker's 3D RMSE on the same motion is 1.5 mm: the stereo
    # figure must beat it.
    assert score['rmse']['xyz_mm'] < 1.3
    assert score['rmse']['axis_deg'] < 1.7
    assert b['axis']['flipped_frames'] == 0
    # Table III from the left image as in mono (measured 100.00 / 99.99 / 100.00 %).
    assert min(score['r2_percent'][k] for k in ('x', 'y', 'angle')) > 99.9
    with BagReader(out / 'bag') as reader:
        topics = reader.topics
        counts = {t: topics[t].message_count for t in (LEFT_IMAGE_TOPIC, RIGHT_IMAGE_TOPIC)}
        frames_ids = {deserialize_message(m.data, PoseStamped).header.frame_id
                      for m in reader.messages(topics=[TRACKER_POSE_TOPIC])}
        diags = [s for m in reader.messages(topics=[DIAGNOSTICS_TOPIC])
                 for s in deserialize_message(m.data, DiagnosticArray).status
                 if s.name.startswith('tracker_node')]
    assert frames_ids == {LEFT_OPTICAL_FRAME}
    # Both eyes of every pair are published; an image the recorder did not record is one it
    # reports (dropped in its queue, or lost in transport: best effort on a loaded machine
    # lost 1 of 120 left images while both suites ran), never one missing in silence.
    sim_log = (out / 'logs' / 'sim_node.log').read_text(errors='replace')
    recorder_log = (out / 'logs' / 'recorder_node.log').read_text(errors='replace')
    published = int(re.findall(r'published (\d+) frames', sim_log)[-1])
    for topic, recorded in counts.items():
        line = re.search(re.escape(topic) + r'\s+\d+\s+\(dropped (\d+), lost in transport (\d+)\)',
                         recorder_log)
        reported = int(line.group(1)) + int(line.group(2)) if line else 0
        assert 0 <= published - recorded <= reported, (topic, published, recorded, reported)
    last = {kv.key: float(kv.value) for kv in diags[-1].values}
    # Images are unpaired only when their partner was lost in transport (measured: none), and
    # none come out of order on one host.
    assert last['pairs'] >= MIN_MATCHED * frames['truth']
    assert last['unpaired_left'] + last['unpaired_right'] <= frames['truth'] - last['pairs']
    assert last['dropped_old'] == 0
