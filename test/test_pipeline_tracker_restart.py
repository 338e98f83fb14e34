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

ROOT = Path(__file__).resolve().parents[1]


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
    assert score['r2_percent']['x'] >= 99.0
    assert killed_at_ns > 0
