"""run_bench's pure parts: figures from section results, the table, the recorder report."""
import json
import math

from bench_pkg.report import json_safe
from bench_pkg.run_bench import (_RECORDED_RE, build_parser, build_rows, extract_figures,
                                 format_table, main)


def test_missing_sections_give_nan_figures_and_na_cells():
    figures = extract_figures({})
    assert figures and all(math.isnan(v) for v in figures.values())
    rows = build_rows(figures)
    text = format_table(rows)
    assert 'n/a' in text and 'tracker per frame' in text
    assert all(r.met is None for r in rows)
    assert json.loads(json.dumps(json_safe(figures)))['tracker_median_ms'] is None


def test_targets_are_judged_from_the_figures():
    sections = {'tracker': {'per_frame': {'fast': {'median_ms': 1.2, 'p95_ms': 2.0},
                                          'floor_hsv_threshold': {'median_ms': 0.6,
                                                                  'p95_ms': 0.8}},
                            'retrack': {'retrack_fps_whole_process': 250.0,
                                        'read_only_fps_whole_process': 500.0}}}
    rows = {r.figure.split(',')[0]: r for r in build_rows(extract_figures(sections))}
    assert rows['tracker per frame'].met is True
    assert rows['tracker per frame'].ratio == 'x2.00'
    assert rows['retrack_bag'].met is False


def test_recorder_report_lines_with_and_without_loss_notes():
    log = ('recorder_node: recorded 5 messages to /tmp/bag\n'
           'recorder_node:   /ECM/camera/image_raw   294  (dropped 1, lost in transport 5)\n'
           'recorder_node:   /clock                   90\n'
           'recorder_node: dropped 1 messages in the recorder (writer queue full)\n')
    assert _RECORDED_RE.findall(log) == [('/ECM/camera/image_raw', '294', '1', '5'),
                                         ('/clock', '90', '', '')]


def test_unknown_section_is_one_line_and_exit_1(capsys):
    assert main(['--only', 'nope']) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and 'unknown section' in err[0]


def test_help_names_quick_and_out():
    text = build_parser().format_help()
    assert '--quick' in text and '--out' in text
