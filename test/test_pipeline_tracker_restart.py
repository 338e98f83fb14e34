"""
The tracker killed and restarted in the middle of a run: the pipeline carries on.

run_pipeline with `--respawn tracker_node`; the test kills the tracker's process with SIGKILL a
few seconds into the run. The supervisor starts it again, the run completes, and the score
reports the frames the tracker missed as lost frames (a gap), not as a failure.
"""
import json
import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from bag_pkg.reader import BagReader
from common_pkg import contract
from common_pkg.stamps import header_ns
from geometry_msgs.msg import PoseStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import CameraInfo

ROOT = Path(__file__).resolve().parents[1]
# Frames on their way to the tracker when it is killed are lost with it: the gap may start a
# little before the kill (measured over three runs: its first frame received 0.003-0.08 s
# before the kill), and it ends when the restarted tracker tracks again (measured 1.97-3.13 s
# after the kill on the loaded machine; 10 s allowed).
BEFORE_KILL_NS = 500_000_000
RESTART_MAX_NS = 10_000_000_000


def _runs(indices: list[int]) -> list[list[int]]:
    """Split sorted indices into runs of consecutive ones."""
    runs: list[list[int]] = []
    for i in indices:
        if runs and i == runs[-1][-1] + 1:
            runs[-1].append(i)
        else:
            runs.append([i])
    return runs


def _processes(domain_id: int, name: str) -> list[int]:
    """Return the pids of the processes in a ROS domain that run the executable `name`."""
    pids = []
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            argv = (entry / 'cmdline').read_bytes().decode(errors='replace').split('\0')
            environ = (entry / 'environ').read_bytes().split(b'\0')
        except OSError:
            continue
        # The node's executable path, not an argument that names it (run_pipeline --respawn).
        runs_it = any('/' in arg and Path(arg).name == name for arg in argv[:2])
        if runs_it and f'ROS_DOMAIN_ID={domain_id}'.encode() in environ:
            pids.append(int(entry.name))
    return pids


def test_tracker_killed_mid_run_is_restarted_and_the_gap_is_scored_as_lost(
        tmp_path, ros_isolation):
    domain_id = ros_isolation
    out = tmp_path / 'run'
    proc = subprocess.Popen(
        [sys.executable, '-m', 'validation_pkg.pipeline.pipeline_cli', '--duration', '8', '--out',
         str(out), '--domain-id', str(domain_id), '--respawn', 'tracker_node', '--quiet',
         # The restart costs frames on purpose (90 % matched here): judged below, not by the
         # default --min-frames of 0.95.
         '--timeout', '240', '--min-frames', '0.5'],
        cwd=ROOT, env=dict(os.environ), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True)
    deadline = time.monotonic() + 120
    while not _processes(domain_id, 'sim_node') and time.monotonic() < deadline:
        time.sleep(0.2)
    assert _processes(domain_id, 'sim_node'), 'the simulator never started'
    time.sleep(4.0)
    victims = _processes(domain_id, 'tracker_node')
    assert victims
    killed_at_ns = time.time_ns()
    for pid in victims:
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stdout[-2000:] + stderr[-3000:]
    assert 'tracker_node died and was restarted 1 time(s)' in stderr

    run = json.loads((out / 'run.json').read_text())['outcome']
    assert run['completed'] and run['restarts'] == {'tracker_node': 1}
    score = json.loads((out / 'score.json').read_text())
    frames = score['frames']
    assert frames['images'] >= 235
    lost = frames['images'] - frames['estimates']
    assert lost >= 3, frames  # the restart takes longer than a few frame periods
    # Tracking resumed after the restart: estimates cover the end of the run.
    assert frames['estimates'] >= 0.5 * frames['images']
    # Measured on the frames tracked: R^2 x 99.994 % and RMSE x 0.44-0.46 px over two runs;
    # the thresholds are the R^2 minus a noise band of 0.044 and 2x the RMSE.
    assert score['r2_percent']['x'] >= 99.95, score['r2_percent']
    assert score['rmse']['x_px'] <= 0.9, score['rmse']

    # The gap is at the kill: the longest run of frames without an estimate starts (by the
    # recorder's wall-clock receive time, the clock of time.time_ns() here) around the kill,
    # ends within the restart time, and tracking resumes after it. A loaded machine may drop
    # a few frames elsewhere (measured: 8 at the start of a run), never as many as the gap.
    with BagReader(out / 'bag') as reader:
        frames_log_ns = {header_ns(deserialize_message(m.data, CameraInfo)): m.log_time_ns
                         for m in reader.messages([contract.CAMERA_INFO_TOPIC])}
        estimated = {header_ns(deserialize_message(m.data, PoseStamped))
                     for m in reader.messages([contract.TRACKER_POSE_TOPIC])}
    order = sorted(frames_log_ns)
    missing = [i for i, t_ns in enumerate(order) if t_ns not in estimated]
    gap = max(_runs(missing), key=len)
    start_s = (frames_log_ns[order[gap[0]]] - killed_at_ns) / 1e9
    end_s = (frames_log_ns[order[gap[-1]]] - killed_at_ns) / 1e9
    assert -BEFORE_KILL_NS / 1e9 <= start_s <= 0.2, (start_s, end_s, missing)
    assert end_s < RESTART_MAX_NS / 1e9, (start_s, end_s)
    assert gap[-1] < len(order) - 1, 'tracking did not resume after the restart'
    assert len(missing) - len(gap) < len(gap), missing
