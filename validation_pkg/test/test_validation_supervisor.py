"""Tests of the pipeline supervisor with small stand-in processes (no ROS needed)."""
from pathlib import Path
import signal
import subprocess
import sys
import textwrap
import time

from common_pkg.contract import DEFAULT_BAND_RGB
import pytest
from validation_pkg.pipeline.graph import NodeSpec, tracker_overrides_for_band
from validation_pkg.pipeline.monitor import Progress
from validation_pkg.pipeline.pipeline_cli import published_frames, Settle
from validation_pkg.pipeline.supervisor import format_param_value, Supervisor

# A stand-in node: prints, then runs until SIGINT (exit 0), for `run_s` seconds or until the
# file `until` exists (exit code). With `events`, it appends '<name> <event> <monotonic s>'
# lines there (CLOCK_MONOTONIC is one clock for every process): orders without a wall-clock
# race.
STANDIN = textwrap.dedent("""
    import os, signal, sys, time
    run_s, code, ignore_int = float(sys.argv[1]), int(sys.argv[2]), sys.argv[3] == '1'
    name, events, until = sys.argv[4], sys.argv[5], sys.argv[6]
    def note(event):
        if events:
            with open(events, 'a') as f:
                f.write(f'{name} {event} {time.monotonic():.6f}\\n')
    stopped = []
    def on_int(*_):
        note('sigint')
        if ignore_int:
            print('ignoring SIGINT', flush=True)
            return
        stopped.append(1)
    signal.signal(signal.SIGINT, on_int)
    note('started')
    print('started', flush=True)
    t0 = time.monotonic()
    while not stopped and (run_s < 0 or time.monotonic() - t0 < run_s) and not (
            until and os.path.exists(until)):
        time.sleep(0.01)
    print('stopping', flush=True)
    note('exit')
    sys.exit(0 if stopped else code)
""")


def _spec(name, drives=False, last=False):
    return NodeSpec(name, 'pkg', name, (), {}, drives_the_run=drives, stop_last=last)


def _cmd(tmp_path: Path, run_s: float, code: int = 0, ignore_int: bool = False,
         name: str = '', events: Path | None = None, until: Path | None = None) -> list[str]:
    script = tmp_path / 'standin.py'
    script.write_text(STANDIN)
    return [sys.executable, str(script), str(run_s), str(code), '1' if ignore_int else '0',
            name, str(events or ''), str(until or '')]


def _events(path: Path) -> dict[tuple[str, str], float]:
    """Return {(node, event): monotonic time} of an events file (the last of each)."""
    out = {}
    for line in path.read_text().splitlines():
        node, event, t_s = line.split()
        out[(node, event)] = float(t_s)
    return out


def _supervisor(tmp_path, commands, **kw):
    specs = [_spec('recorder', last=True), _spec('tracker'), _spec('sim', drives=True)]
    return Supervisor(specs, tmp_path / 'logs', dict(__import__('os').environ),
                      commands=commands, **kw)


def test_clean_run_stops_everyone_with_sigint(tmp_path):
    sup = _supervisor(tmp_path, {'recorder': _cmd(tmp_path, -1), 'tracker': _cmd(tmp_path, -1),
                                 'sim': _cmd(tmp_path, 0.5)})
    ready_calls = []
    progress_calls = []
    outcome = sup.run(ready=lambda: [] if ready_calls.append(1) or len(ready_calls) > 2
                      else ['waiting'],
                      progress=lambda: progress_calls.append(1), progress_period_s=0.1)
    assert outcome.completed and outcome.clean, outcome
    assert outcome.exit_codes == {'recorder': 0, 'tracker': 0, 'sim': 0}
    assert len(ready_calls) == 3
    assert progress_calls
    for node in sup.nodes:
        assert 'stopping' in ''.join(node.tail())


def test_recorder_is_stopped_after_the_others(tmp_path):
    events = tmp_path / 'events.txt'
    sup = _supervisor(tmp_path, {
        'recorder': _cmd(tmp_path, -1, name='recorder', events=events),
        'tracker': _cmd(tmp_path, -1, name='tracker', events=events),
        'sim': _cmd(tmp_path, 0.3, name='sim', events=events)}, drain_s=0.3)
    outcome = sup.run()
    assert outcome.completed and outcome.clean, outcome
    t = _events(events)
    # The recorder's SIGINT comes after the tracker exited, and at least the drain later
    # (the supervisor starts the drain once it has seen the exit: a lower bound, no race).
    assert t[('tracker', 'sigint')] < t[('tracker', 'exit')] < t[('recorder', 'sigint')]
    assert t[('recorder', 'sigint')] - t[('tracker', 'exit')] >= 0.3


def test_crashing_node_stops_the_rest_and_is_named(tmp_path):
    sup = _supervisor(tmp_path, {'recorder': _cmd(tmp_path, -1), 'tracker': _cmd(tmp_path, 0.3, 3),
                                 'sim': _cmd(tmp_path, 30)})
    t0 = time.monotonic()
    outcome = sup.run()
    assert time.monotonic() - t0 < 15
    assert not outcome.completed
    assert outcome.failed_node == 'tracker'
    assert 'code 3' in outcome.failure
    assert outcome.exit_codes['sim'] == 0 and outcome.exit_codes['recorder'] == 0


def test_respawned_node_is_restarted_and_the_run_carries_on(tmp_path):
    specs = [_spec('recorder', last=True), _spec('tracker'), _spec('sim', drives=True)]
    sup = Supervisor(specs, tmp_path / 'logs', dict(__import__('os').environ),
                     commands={'recorder': _cmd(tmp_path, -1), 'tracker': _cmd(tmp_path, 0.3, 9),
                               'sim': _cmd(tmp_path, -1)},
                     respawn=['tracker'], max_restarts=2)
    outcome = sup.run()
    # The tracker crashes 0.3 s after each start: restarted twice, then the third crash fails
    # the run (the simulator runs until stopped, so no start-up time on a loaded machine can
    # end the run first).
    assert outcome.restarts == {'tracker': 2}
    assert outcome.failed_node == 'tracker'
    assert 'restart 2 of 2' in ''.join(sup.node('tracker').tail(50))


def test_one_restart_keeps_the_run(tmp_path):
    specs = [_spec('recorder', last=True), _spec('tracker'), _spec('sim', drives=True)]
    events, sim_done = tmp_path / 'events.txt', tmp_path / 'sim_done'
    sup = Supervisor(specs, tmp_path / 'logs', dict(__import__('os').environ),
                     commands={'recorder': _cmd(tmp_path, -1),
                               'tracker': _cmd(tmp_path, -1, name='tracker', events=events),
                               'sim': _cmd(tmp_path, -1, until=sim_done)},
                     respawn=['tracker'])

    def kill_tracker_once(state={'killed': False}):
        # Kill the tracker once; end the run (the simulator's file) only when the restarted
        # tracker has started: counts of starts, not a race with a 1.5 s simulator.
        starts = events.read_text().count('tracker started') if events.exists() else 0
        if not state['killed'] and starts == 1:
            sup.node('tracker').signal(signal.SIGKILL)
            state['killed'] = True
        elif state['killed'] and starts == 2:
            sim_done.touch()

    outcome = sup.run(progress=kill_tracker_once, progress_period_s=0.1,
                      run_timeout_s=60.0)
    assert outcome.completed and outcome.restarts == {'tracker': 1}
    assert outcome.exit_codes['tracker'] == 0


def test_failing_driver_is_a_failure(tmp_path):
    sup = _supervisor(tmp_path, {'recorder': _cmd(tmp_path, -1), 'tracker': _cmd(tmp_path, -1),
                                 'sim': _cmd(tmp_path, 0.2, 2)})
    outcome = sup.run()
    assert not outcome.completed and outcome.failed_node == 'sim'


def test_node_ignoring_sigint_is_killed(tmp_path):
    sup = _supervisor(tmp_path, {'recorder': _cmd(tmp_path, -1),
                                 'tracker': _cmd(tmp_path, -1, ignore_int=True),
                                 'sim': _cmd(tmp_path, 0.2)}, stop_timeout_s=1.0)
    outcome = sup.run()
    assert outcome.completed and not outcome.clean
    assert outcome.killed == ['tracker']
    assert outcome.exit_codes['tracker'] == -signal.SIGKILL


def test_graph_never_ready_fails_with_a_reason(tmp_path):
    sup = _supervisor(tmp_path, {'recorder': _cmd(tmp_path, -1), 'tracker': _cmd(tmp_path, -1),
                                 'sim': _cmd(tmp_path, 0.2)})
    outcome = sup.run(ready=lambda: ['/x: 0/1 subscribers'], ready_timeout_s=0.5)
    assert outcome.failed_node == 'graph' and 'did not connect' in outcome.failure
    assert '/x: 0/1 subscribers' in outcome.failure
    assert outcome.exit_codes['sim'] is None  # never started


def test_run_timeout(tmp_path):
    sup = _supervisor(tmp_path, {'recorder': _cmd(tmp_path, -1), 'tracker': _cmd(tmp_path, -1),
                                 'sim': _cmd(tmp_path, 60)})
    outcome = sup.run(run_timeout_s=0.5)
    assert not outcome.completed and 'longer than' in outcome.failure


@pytest.mark.parametrize('value, text', [
    (True, 'true'), (3, '3'), (0.5, '0.5'), ('a b', "'a b'"), ("it's", "'it''s'"),
    ([1, 2], '[1,2]'),
])
def test_format_param_value(value, text):
    assert format_param_value(value) == text


def test_tracker_hue_window_follows_the_band_colour():
    assert tracker_overrides_for_band(DEFAULT_BAND_RGB) == {}
    blue = tracker_overrides_for_band((0.1, 0.2, 0.9))
    assert blue['band_h_min'] < 115 < blue['band_h_max']
    red = tracker_overrides_for_band((0.9, 0.05, 0.05))
    assert red['band_h_min'] > red['band_h_max']  # wraps through hue 0
    with pytest.raises(ValueError):
        tracker_overrides_for_band((0.5, 0.5, 0.5))


def test_consumers_settle_before_they_are_stopped(tmp_path):
    sup = _supervisor(tmp_path, {'recorder': _cmd(tmp_path, -1), 'tracker': _cmd(tmp_path, -1),
                                 'sim': _cmd(tmp_path, 0.2)})
    calls = []
    outcome = sup.run(settled=lambda: calls.append(time.monotonic()) or len(calls) > 10)
    assert outcome.completed and outcome.clean
    assert len(calls) == 11
    # Never settling only delays the stop by the timeout; the run still completes.
    sup = _supervisor(tmp_path / 'b', {'recorder': _cmd(tmp_path, -1),
                                       'tracker': _cmd(tmp_path, -1), 'sim': _cmd(tmp_path, 0.2)})
    t0 = time.monotonic()
    outcome = sup.run(settled=lambda: False, settle_timeout_s=0.5)
    assert outcome.completed and time.monotonic() - t0 >= 0.5


def test_run_pipeline_output_below_a_file_is_one_line(tmp_path):
    blocker = tmp_path / 'file'
    blocker.write_text('x')
    result = subprocess.run([sys.executable, '-m', 'validation_pkg.pipeline.pipeline_cli', '--out',
                             str(blocker / 'run'), '--duration', '1'],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 1
    assert 'Traceback' not in result.stderr
    assert 'cannot create the output folder' in result.stderr


class _Monitor:
    """A stand-in of PipelineMonitor with fixed progress."""

    def __init__(self, diagnostics: dict[str, dict[str, str]], truths: int = 0,
                 estimates: int = 0) -> None:
        self._progress = Progress(1.0, estimates, truths, diagnostics)

    def progress(self) -> Progress:
        return self._progress


def test_the_run_end_is_read_from_the_simulators_diagnostics(tmp_path: Path) -> None:
    assert published_frames({'state': 'done', 'frames_published': '120',
                             'frames_total': '150'}) == 120
    # Its last status before it exited said running: the count it was to publish.
    assert published_frames({'state': 'running', 'frames_published': '100',
                             'frames_total': '150'}) == 150
    assert published_frames({'state': 'done'}) is None
    log = tmp_path / 'sim_node.log'
    log.write_text('[INFO] published 99 frames (3.300 s sim time): done\n')
    sim = {'sim_node: simulation': {'state': 'done', 'frames_published': '120',
                                    'frames_total': '150'}}
    assert Settle(_Monitor(sim), log).published() == 120
    assert Settle(_Monitor(sim, truths=120, estimates=120), log)()
    assert not Settle(_Monitor(sim, truths=119, estimates=120), log, quiet_s=60.0)()
    # No diagnostics of the simulator ever arrived: the log line is the fallback.
    assert Settle(_Monitor({}), log).published() == 99
    assert Settle(_Monitor({}), tmp_path / 'missing.log').published() is None
