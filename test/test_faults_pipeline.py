"""Faults of the whole pipeline: signals, parent death, full disks, big images, domains, input."""
import json
import os
from pathlib import Path
import re
import signal
import subprocess
import sys
import textwrap
import time

from bag_pkg.reader import BagReader
from bag_pkg.writer import BagWriter
import pytest
import rclpy
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from validation_pkg.errors import PipelineError
from validation_pkg.pipeline.dds_profile import run_profile, segment_bytes_for
from validation_pkg.pipeline.graph import NodeSpec
from validation_pkg.pipeline.pipeline_cli import choose_domain
from validation_pkg.pipeline.run_checks import bag_state, DEFAULT_DOMAIN_RANGE, frames_verdict
from validation_pkg.pipeline.supervisor import Supervisor
from validation_pkg.recording.recorder import Recording
from validation_pkg.scoring.score import score_bag
from validation_pkg.scoring.synthetic import SyntheticSpec, write_synthetic_bag

ROOT = Path(__file__).resolve().parents[1]
VENV_BIN = Path(sys.executable).parent
PIPELINE = [sys.executable, '-m', 'validation_pkg.pipeline.pipeline_cli']
SHIPPED_PROFILE = ROOT / 'validation_pkg' / 'config' / 'fastdds_profile.xml'

# A stand-in node that logs every signal it gets; SIGINT ends it after `finish_s` (a recorder
# finishing its bag), SIGTERM is ignored (as the recorder ignores it while finishing).
LOGGING_STANDIN = textwrap.dedent("""
    import signal, sys, time
    finish_s, log = float(sys.argv[1]), open(sys.argv[2], 'a', buffering=1)
    got = []
    def on(sig, _):
        log.write(signal.Signals(sig).name + '\\n')
        got.append(sig)
    signal.signal(signal.SIGINT, on)
    signal.signal(signal.SIGTERM, on)
    while signal.SIGINT not in got:
        time.sleep(0.01)
    t0 = time.monotonic()
    while time.monotonic() - t0 < finish_s:
        time.sleep(0.01)
    log.write('finished\\n')
""")


def _standin(tmp_path: Path, name: str, finish_s: float) -> list[str]:
    script = tmp_path / 'standin.py'
    script.write_text(LOGGING_STANDIN)
    return [sys.executable, str(script), str(finish_s), str(tmp_path / f'{name}.signals')]


def _spec(name: str, drives: bool = False, last: bool = False) -> NodeSpec:
    return NodeSpec(name, 'pkg', name, (), {}, drives_the_run=drives, stop_last=last)


def _alive(pattern: str) -> list[str]:
    out = subprocess.run(['pgrep', '-af', pattern], capture_output=True, text=True).stdout
    return [line for line in out.splitlines() if 'pgrep' not in line]


# -- 1, 2: signals, ordered stop, escalation ---------------------------------------------------

@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_stop_in_order_like_ctrl_c(tmp_path, sig):
    commands = {'recorder': _standin(tmp_path, 'recorder', 0.2),
                'tracker': _standin(tmp_path, 'tracker', 0.0),
                'sim': _standin(tmp_path, 'sim', 0.0)}
    sup = Supervisor([_spec('recorder', last=True), _spec('tracker'),
                      _spec('sim', drives=True)], tmp_path / 'logs', dict(os.environ),
                     commands=commands, drain_s=0.2)
    restore = sup.install_signal_handlers()
    try:
        # The signal arrives from outside while the run goes on, as `timeout` sends it.
        subprocess.Popen(['sh', '-c', f'sleep 0.5; kill -{sig.name[3:]} {os.getpid()}'])
        outcome = sup.run(progress_period_s=0.1)
    finally:
        restore()
    assert outcome.interrupted and outcome.signal_number == sig
    assert outcome.exit_codes == {'recorder': 0, 'tracker': 0, 'sim': 0}
    assert not outcome.killed
    tracker_done = (tmp_path / 'tracker.signals').stat().st_mtime
    assert (tmp_path / 'recorder.signals').read_text().split() == ['SIGINT', 'finished']
    assert (tmp_path / 'recorder.signals').stat().st_mtime >= tracker_done


def test_second_ctrl_c_escalates_per_node_and_the_recorder_gets_sigint_first(tmp_path):
    # A producer that ignores SIGINT (stuck) and a recorder that needs 1 s to finish.
    stuck = tmp_path / 'stuck.py'
    stuck.write_text('import signal, time\nsignal.signal(signal.SIGINT, signal.SIG_IGN)\n'
                     'signal.signal(signal.SIGTERM, signal.SIG_IGN)\ntime.sleep(60)\n')
    commands = {'recorder': _standin(tmp_path, 'recorder', 1.0),
                'tracker': [sys.executable, str(stuck)],
                'sim': _standin(tmp_path, 'sim', 0.0)}
    sup = Supervisor([_spec('recorder', last=True), _spec('tracker'),
                      _spec('sim', drives=True)], tmp_path / 'logs', dict(os.environ),
                     commands=commands, escalate_grace_s=0.5, stop_timeout_s=10.0)
    restore = sup.install_signal_handlers()
    try:
        subprocess.Popen(['sh', '-c', f'sleep 0.5; kill -INT {os.getpid()}; sleep 0.3; '
                                      f'kill -INT {os.getpid()}'])
        t0 = time.monotonic()
        outcome = sup.run(progress_period_s=0.1)
        took_s = time.monotonic() - t0
    finally:
        restore()
    assert outcome.interrupted and outcome.escalated
    assert outcome.killed == ['tracker']           # only the stuck one, after its grace
    assert outcome.exit_codes['tracker'] == -signal.SIGKILL
    # The recorder got SIGINT, was never killed and finished.
    assert outcome.exit_codes['recorder'] == 0
    assert (tmp_path / 'recorder.signals').read_text().split() == ['SIGINT', 'finished']
    assert took_s < 5.0   # 0.8 s of signals, 0.5 s grace, 1 s finishing (measured ~2.6 s)


def test_bag_state_names_recover_bag_when_unfinished(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'bag_0.mcap').write_bytes(b'\x89MCAP0\r\n')
    state = bag_state(bag)
    assert not state.finished and f'recover_bag {bag}' in state.message
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {}\n')
    assert bag_state(bag).finished


# -- 1, parent death, 5, 6, 9 on the real pipeline --------------------------------------------

def _run_pipeline(args: list[str], **kw) -> subprocess.Popen:
    env = dict(os.environ)
    env.pop('ROS_DOMAIN_ID', None)   # run_pipeline picks a free one
    return subprocess.Popen(PIPELINE + args, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True, **kw)


@pytest.mark.slow
def test_sigterm_mid_run_finishes_the_bag_and_writes_run_json(tmp_path):
    out = tmp_path / 'run'
    proc = _run_pipeline(['--out', str(out), '--quiet', '--duration', '20'])
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (out / 'logs' / 'sim_node.log').exists():
        time.sleep(0.2)
    time.sleep(3.0)   # the simulator runs (or still imports: then it exits 130)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 128 + signal.SIGTERM, err
    assert 'interrupted by SIGTERM' in err and 'is finished' in err, err
    assert 'Traceback' not in err
    run = json.loads((out / 'run.json').read_text())
    assert run['outcome']['signal'] == 'SIGTERM'
    # Every node stopped by our SIGINT: 0, or 130 for one still importing its modules.
    assert run['outcome']['exit_codes']['recorder_node'] == 0, run
    assert set(run['outcome']['exit_codes'].values()) <= {0, 130}, run
    assert not run['outcome']['killed'] and not run['outcome']['not_started'], run
    assert (out / 'bag' / 'metadata.yaml').is_file()
    assert not _alive(str(out))


def _nodes_in_domain(domain: str) -> list[str]:
    """Return the node processes running with this ROS_DOMAIN_ID (read from /proc)."""
    found = []
    for pid in filter(str.isdigit, os.listdir('/proc')):
        try:
            environ = Path(f'/proc/{pid}/environ').read_bytes().split(b'\0')
            cmdline = Path(f'/proc/{pid}/cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        if f'ROS_DOMAIN_ID={domain}'.encode() in environ and \
                any(part.endswith(b'_node') for part in cmdline):
            found.append(b' '.join(cmdline).decode(errors='replace'))
    return found


@pytest.mark.slow
def test_sigkill_of_run_pipeline_stops_the_nodes_and_the_bag_is_finished(tmp_path):
    out = tmp_path / 'run'
    proc = _run_pipeline(['--out', str(out), '--quiet', '--duration', '20'])
    domain = re.search(r'domain (\d+)', proc.stderr.readline()).group(1)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (out / 'logs' / 'sim_node.log').exists():
        time.sleep(0.2)
    time.sleep(3.0)
    running = _nodes_in_domain(domain)
    assert len(running) == 4, running
    proc.kill()
    proc.communicate(timeout=10)
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and _nodes_in_domain(domain):
        time.sleep(0.1)
    # Every node stopped by itself (measured: all four within 1.0 s).
    assert not _nodes_in_domain(domain)
    assert (out / 'bag' / 'metadata.yaml').is_file()
    assert BagReader(str(out / 'bag')).topics
    assert 'published 600 frames' not in (out / 'logs' / 'sim_node.log').read_text()


@pytest.mark.slow
def test_a_failed_score_is_a_failed_run(tmp_path):
    # Two frames cannot be scored: the run must not exit 0.
    out = tmp_path / 'run'
    proc = _run_pipeline(['--out', str(out), '--quiet', '--duration', '0.07'])
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    assert 'run_pipeline: error: scoring failed' in err, err
    assert json.loads((out / 'run.json').read_text())['score_exit_code'] == 1


def test_min_frames_verdict_says_how_many():
    assert frames_verdict(96, 100, 0.95) is None
    message = frames_verdict(90, 100, 0.95)
    assert message and 'only 90 of 100' in message and '95 %' in message


@pytest.mark.parametrize('args, message', [
    (['--domain-id', '-5'], '--domain-id must be in [0, 232]'),
    (['--domain-id', '300'], '--domain-id must be in [0, 232]'),
    (['--duration', '-1'], '--duration must be'),
    (['--duration', 'nan'], '--duration must be'),
    (['--seed', '4000000000'], '--seed must be in [0, 2147483647]'),
    (['--timeout', '-1'], '--timeout must be a positive number'),
    (['--min-frames', '2'], '--min-frames must be a fraction'),
])
def test_bad_arguments_are_one_line_before_anything_starts(tmp_path, args, message):
    out = tmp_path / 'run'
    proc = _run_pipeline(['--out', str(out)] + args)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert err.strip().splitlines() == [f'run_pipeline: error: {err.split("error: ")[1].strip()}']
    assert message in err
    assert not out.exists()


def test_out_with_files_is_refused_without_force(tmp_path):
    out = tmp_path / 'run'
    out.mkdir()
    (out / 'score.json').write_text('{"mine": 1}\n')
    proc = _run_pipeline(['--out', str(out)])
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and 'holds files already (score.json)' in err
    assert (out / 'score.json').read_text() == '{"mine": 1}\n'


def test_a_stereo_scenario_over_compressed_transport_is_refused_before_it_starts(tmp_path):
    # The stereo tracker reads raw images: a run would record and track no pair at all.
    proc = _run_pipeline(['--out', str(tmp_path / 'run'), '--scenario', 'suture_stereo',
                          '--image-transport', 'compressed', '--duration', '3'])
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert err.strip() == ("run_pipeline: error: scenario 'suture_stereo' is stereo: the stereo "
                           'tracker takes raw images only, not --image-transport compressed')
    assert not (tmp_path / 'run').exists()


def test_deeply_nested_scenario_is_one_line(tmp_path):
    scenario = tmp_path / 'deep.yaml'
    scenario.write_text('a: ' + '[' * 500 + ']' * 500 + '\n')
    proc = _run_pipeline(['--out', str(tmp_path / 'run'), '--scenario', str(scenario)])
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert len(err.strip().splitlines()) == 1 and 'nested too deeply' in err, err
    assert 'RecursionError' not in err


# -- 6: domains --------------------------------------------------------------------------------

def test_a_domain_with_a_foreign_publisher_is_refused():
    domain = int(os.environ['ROS_DOMAIN_ID'])
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        other = Node('another_pipeline', context=context)
        other.create_publisher(Clock, '/clock', 10)
        with pytest.raises(PipelineError, match=f'domain {domain} is in use: .*/clock'):
            choose_domain(domain, None)
        other.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


@pytest.mark.parametrize('name', ['pipeline_monitor', 'recorder_node'])
def test_a_domain_where_another_run_is_starting_is_refused(name):
    # The other run's monitor (or a node of it) is up but nothing publishes yet: the window in
    # which two runs given the same domain both went ahead on a loaded machine.
    domain = int(os.environ['ROS_DOMAIN_ID'])
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        other = Node(name, context=context)
        with pytest.raises(PipelineError, match=f'domain {domain} is in use: another run is '
                           f'starting there \\(nodes {name}\\)'):
            choose_domain(domain, None)
        other.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_a_domain_with_an_unrelated_node_only_is_kept():
    domain = int(os.environ['ROS_DOMAIN_ID'])
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        other = Node('a_users_own_node', context=context)
        chosen, monitor = choose_domain(domain, None)
        monitor.close()
        assert chosen == domain
        other.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_two_interleaved_sources_make_the_score_invalid(tmp_path):
    # Two runs on one domain: their messages alternate in the recording.
    write_synthetic_bag(tmp_path / 'a', SyntheticSpec(frames=60, start_s=100))
    write_synthetic_bag(tmp_path / 'b', SyntheticSpec(frames=60, start_s=200, seed=1))
    a, b = BagReader(str(tmp_path / 'a')), BagReader(str(tmp_path / 'b'))
    with BagWriter(str(tmp_path / 'mixed')) as writer:
        for topic, info in a.topics.items():
            writer.add_topic(topic, info.msg_type)
        for i, (ma, mb) in enumerate(zip(a.messages(), b.messages())):
            writer.write(ma.topic, ma.data, 10**9 + 2 * i, ma.publish_time_ns)
            writer.write(mb.topic, mb.data, 10**9 + 2 * i + 1, mb.publish_time_ns)
    assert score_bag(tmp_path / 'a').scores['valid'] is True
    mixed = score_bag(tmp_path / 'mixed')
    assert mixed.scores['valid'] is False
    assert any(w.startswith('SCORE INVALID: /PSM1/tracker/marker_pose has stamps going '
                            'backwards') for w in mixed.warnings), mixed.warnings


def test_default_domains_stay_out_of_the_test_range():
    assert min(DEFAULT_DOMAIN_RANGE) > 200 and max(DEFAULT_DOMAIN_RANGE) == 232


# -- 3: recorder write errors -------------------------------------------------------------------

def test_a_failing_idle_flush_stops_the_recording_and_keeps_what_was_written(tmp_path):
    rec = Recording(str(tmp_path / 'bag'), compression='none', chunk_interval_s=0.05)
    rec.add_topic('/t', 'std_msgs/msg/String', [])
    assert rec.submit('/t', b'\x00\x01\x00\x00\x02\x00\x00\x00a\x00', 1, 1)
    time.sleep(0.3)   # written and flushed by age

    def full(*_args):
        raise OSError(28, 'No space left on device')
    rec._writer.flush_due = full
    deadline = time.monotonic() + 2.0
    while rec.error is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert rec.error and 'No space left on device' in rec.error
    assert rec._thread.is_alive()   # the writer thread did not die with a traceback
    assert not rec.submit('/t', b'x' * 1000, 2, 2)   # nothing more kept in memory
    assert rec.stats().queued_bytes == 0
    summary = rec.stop()
    assert summary.error and summary.written['/t'] == 1
    assert BagReader(str(tmp_path / 'bag')).topics


@pytest.fixture
def small_tmpfs(tmp_path):
    """Mount a 3 MiB tmpfs (root only) and unmount it afterwards."""
    mount = tmp_path / 'small'
    mount.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=3m', 'tmpfs', str(mount)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.fail(f'cannot mount a tmpfs (the test needs root): {done.stderr.strip()}')
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], check=False)


@pytest.mark.slow
def test_a_full_disk_under_run_pipeline_names_the_recorder_as_the_cause(small_tmpfs):
    out = small_tmpfs / 'run'
    proc = _run_pipeline(['--out', str(out), '--quiet', '--duration', '20',
                          '--real-time-factor', '0'])
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 1, err
    headline = next(line for line in err.splitlines() if 'exited with code' in line)
    assert headline.startswith('run_pipeline: recorder_node exited with code 1 before the run '
                               'ended: recorder_node: error: writing '), err
    assert 'disk full' in headline, err
    assert 'run finished' not in err and 'Traceback' not in err, err
    assert not _alive(str(out))
    # What was written before the failure is a finished bag (or recover_bag's to finish).
    bag = out / 'bag'
    assert (bag / 'metadata.yaml').is_file() or 'recover_bag' in err
    if (bag / 'metadata.yaml').is_file():
        assert BagReader(str(bag)).topics


# -- 4: large images -----------------------------------------------------------------------------

def test_large_images_get_a_segment_sized_for_them_or_are_refused(tmp_path):
    assert run_profile(SHIPPED_PROFILE, tmp_path, 640, 480) == SHIPPED_PROFILE
    sized = run_profile(SHIPPED_PROFILE, tmp_path, 4096, 3072, shm_free=2**34)
    assert sized.parent == tmp_path
    assert f'<segment_size>{segment_bytes_for(4096, 3072)}</segment_size>' in sized.read_text()
    assert segment_bytes_for(4096, 3072) >= 4 * 4096 * 3072 * 3
    with pytest.raises(PipelineError, match='/dev/shm has 100 MiB free'):
        run_profile(SHIPPED_PROFILE, tmp_path, 4096, 3072, shm_free=100 * 2**20)


def test_sim_node_refuses_images_its_profile_cannot_carry(tmp_path):
    scenario = tmp_path / 'big.yaml'
    text = (ROOT / 'sim_pkg' / 'scenarios' / 'suture.yaml').read_text()
    scenario.write_text(text.replace('width: 640', 'width: 4096').replace('height: 480',
                                                                          'height: 3072'))
    env = dict(os.environ, FASTRTPS_DEFAULT_PROFILES_FILE=str(SHIPPED_PROFILE))
    proc = subprocess.run([str(VENV_BIN / 'sim_node'), '--ros-args', '-p',
                           f'scenario:={scenario}'], capture_output=True, text=True, env=env,
                          timeout=60)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        'sim_node: error: a 4096x3072 rgb8 image (36.0 MiB) does not fit the 8.0 MiB '
        f'shared-memory segment of {SHIPPED_PROFILE}: it would be lost in transport; run it '
        'through run_pipeline (which sizes the segment) or give a profile with a larger '
        'segment_size']


# -- 7: outputs over inputs --------------------------------------------------------------------

@pytest.mark.parametrize('target', ['bag/bag_0.mcap', 'bag/metadata.yaml', 'bag'])
def test_calibrate_tracker_never_writes_over_the_recording(tmp_path, target):
    bag = tmp_path / 'bag'
    with BagWriter(str(bag)) as writer:
        writer.add_topic('/t', 'std_msgs/msg/String', [])
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    proc = subprocess.run([str(VENV_BIN / 'calibrate_tracker'), str(bag), '--out',
                           str(tmp_path / target), '--force'], capture_output=True, text=True)
    assert proc.returncode == 1
    assert proc.stderr.startswith('calibrate_tracker: error: --out ') and \
        len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert {p.name: p.read_bytes() for p in bag.iterdir()} == before


def test_calibrate_tracker_refuses_an_existing_file_without_force(tmp_path):
    bag = tmp_path / 'bag'
    with BagWriter(str(bag)) as writer:
        writer.add_topic('/t', 'std_msgs/msg/String', [])
    mine = tmp_path / 'notes.yaml'
    mine.write_text('mine: 1\n')
    proc = subprocess.run([str(VENV_BIN / 'calibrate_tracker'), str(bag), '--out', str(mine)],
                          capture_output=True, text=True)
    assert proc.returncode == 1 and 'exists already' in proc.stderr
    assert mine.read_text() == 'mine: 1\n'


def test_score_bag_never_writes_into_the_recording(tmp_path):
    write_synthetic_bag(tmp_path / 'bag', SyntheticSpec(frames=30))
    before = sorted(p.name for p in (tmp_path / 'bag').iterdir())
    proc = subprocess.run([str(VENV_BIN / 'score_bag'), str(tmp_path / 'bag'), '--out',
                           str(tmp_path / 'bag')], capture_output=True, text=True)
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [
        f'score_bag: error: --out {tmp_path / "bag"} is the input {tmp_path / "bag"}: '
        'refusing to write into it (choose another folder)']
    assert sorted(p.name for p in (tmp_path / 'bag').iterdir()) == before


# -- 10: SIGINT during start-up ----------------------------------------------------------------

def test_sigint_while_a_node_imports_its_modules_is_one_line_and_130(tmp_path):
    # A node executable as the console scripts are: the kit first, then heavy imports (rclpy's
    # message packages, OpenCV, MuJoCo: 0.3-0.6 s here); SIGINT as soon as the kit is in.
    script = tmp_path / 'slow_node'
    script.write_text(f'#!{sys.executable}\n'
                      'import common_pkg.node_kit\n'
                      'print("kit", flush=True)\n'
                      'import cv2, mujoco, time\n'
                      'time.sleep(5)\n')
    script.chmod(0o755)
    proc = subprocess.Popen([str(script)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    assert proc.stdout.readline() == 'kit\n'
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 130, err
    assert err.strip() == 'slow_node: interrupted while starting'


@pytest.mark.parametrize('delay_s', [0.5, 1.0, 2.5])
def test_sigint_while_a_node_starts_is_one_line(tmp_path, delay_s):
    # After Python's own start-up (~20-40 ms idle, up to ~0.3 s with both cores busy), before
    # and after rclpy.init: one line and 130, or the normal exit 0; never a traceback.
    proc = subprocess.Popen([str(VENV_BIN / 'recorder_node'), '--ros-args', '-p',
                             f'output:={tmp_path / "bag"}'], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)
    time.sleep(delay_s)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)
    assert 'Traceback' not in err, err
    assert proc.returncode in (0, 130), err
    if proc.returncode == 130:
        assert err.strip() == 'recorder_node: interrupted while starting'
