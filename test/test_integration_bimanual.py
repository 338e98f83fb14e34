"""
Two instruments over real DDS: the bimanual scenario tracked, each arm on its own topics, scored.

Runs `run_pipeline --scenario bimanual_suture` for its first 9.5 s of sim time (sim with both
arms, two kinematics nodes, the tracker with instruments [PSM1, PSM2], recorder: separate
processes in a domain of their own). The window holds PSM2 passing in front of PSM1 until
PSM1's band is fully hidden (from 8.2 s). Checked: both arms' estimates recorded on their own
topics with their own status, no identity swap, no pose on a frame where a band is fully
hidden, and each arm's position on the frames where its band is at least half visible.
"""
import json
import os
from pathlib import Path
import subprocess
import sys

from bag_pkg.reader import BagReader
from common_pkg.contract import PSM, PSM2, tracker_pose_topic, tracker_status_topic
from diagnostic_msgs.msg import DiagnosticStatus
import pytest
from rclpy.serialization import deserialize_message

ROOT = Path(__file__).resolve().parents[1]
DURATION_S = 9.5
# The run's matched frames are PSM1's, whose band the scenario hides or half hides for part
# of the window: 0.5 checks that the pipeline ran, not the tracker.
MIN_MATCHED = 0.5

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def bimanual_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('bimanual') / 'run'
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)  # the pipeline picks a domain of its own
    result = subprocess.run(
        [sys.executable, '-m', 'validation_pkg.pipeline.pipeline_cli', '--scenario',
         'bimanual_suture', '--duration', str(DURATION_S), '--out', str(out), '--timeout',
         '300', '--min-frames', str(MIN_MATCHED)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=400)
    return out, result


def test_bimanual_run_exits_cleanly(bimanual_run):
    out, result = bimanual_run
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]


def test_each_arm_is_tracked_on_its_own_topics(bimanual_run):
    out, _ = bimanual_run
    with BagReader(out / 'bag') as reader:
        topics = reader.topics
        for arm in (PSM, PSM2):
            assert topics[tracker_pose_topic(arm)].message_count > 0.5 * DURATION_S * 30
            ids = {deserialize_message(m.data, DiagnosticStatus).hardware_id
                   for m in reader.messages(topics=[tracker_status_topic(arm)])}
            assert ids == {arm}


def test_no_swap_no_pose_on_a_hidden_band(bimanual_run):
    out, _ = bimanual_run
    block = json.loads((out / 'score.json').read_text())['instruments']
    assert block['names'] == [PSM, PSM2]
    assert block['identity_swaps']['total'] == 0
    per = block['per_instrument']
    assert per[PSM]['visibility_source'] == 'mask' == per[PSM2]['visibility_source']
    # The window does hide PSM1's band (measured on the full run: 79 frames, from 8.2 s).
    assert per[PSM]['frames_hidden'] > 0
    for arm in (PSM, PSM2):
        assert per[arm]['false_detections_hidden'] == 0, arm
        r2 = per[arm]['r2_percent_visible']
        # Measured over the full 20 s: x 99.93 / 99.93, y 99.46 / 99.83 %; the angle is
        # reported, not checked (docs/tracker.md: PSM2's direction on re-entry).
        assert r2['x'] > 99.0 and r2['y'] > 99.0, (arm, r2)
    assert (out / 'plot_instruments.png').stat().st_size > 0
    assert (out / PSM2 / 'score.json').exists()
