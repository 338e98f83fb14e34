"""Outputs of the scorer: score.json, report.md and the Table III text the pipeline prints."""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Sequence

from common_pkg.output_files import write_text_atomic
from validation_pkg.scoring.evaluate import PAPER_TABLE3
from validation_pkg.scoring.filtered import filtered_section
from validation_pkg.scoring.metrics_3d import section_3d
from validation_pkg.scoring.paper_preset import paper_preset_section

TABLE3_ROWS = (('x', 'X position'), ('y', 'Y position'), ('angle', 'Rotation'),
               ('overall', 'Overall'))


def _num(value: Any, fmt: str = '.2f') -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return 'n/a'
    return format(value, fmt)


def json_ready(value: Any) -> Any:
    """Return a copy with NaN and infinities as None (JSON has no NaN)."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if hasattr(value, 'item') and callable(value.item):  # numpy scalars
        return json_ready(value.item())
    return value


def write_score_json(path: str | Path, scores: dict[str, Any]) -> Path:
    """Write score.json (strict JSON: undefined values are null)."""
    out = Path(path)
    write_text_atomic(out, json.dumps(json_ready(scores), indent=2, allow_nan=False) + '\n')
    return out


def format_table3(scores: dict[str, Any]) -> str:
    """
    Return Table III (R^2 in percent) as text, ours beside the paper's.

    Columns: the metric/pixel evaluation, the paper's chain (cm, eq. 24), the paper's values.
    """
    r2 = scores.get('r2_percent', {})
    chain = scores.get('paper_chain', {})
    chain_r2 = chain.get('r2_percent', {}) if chain.get('evaluated') else {}
    vel = scores.get('r2_velocity_percent', {})
    acc = scores.get('r2_acceleration_percent', {})
    lines = ['Table III: R^2 (%) of the estimate against the ground truth',
             f'{"":<12} {"ours (px/deg)":>14} {"ours (paper chain)":>19} {"paper":>8}'
             f' {"velocity":>9} {"accel.":>8}']
    for key, label in TABLE3_ROWS:
        lines.append(f'{label:<12} {_num(r2.get(key)):>14} {_num(chain_r2.get(key)):>19} '
                     f'{_num(PAPER_TABLE3[key]):>8} {_num(vel.get(key)):>9} '
                     f'{_num(acc.get(key)):>8}')
    f = scores.get('frames', {})
    lines.append(f'frames: {f.get("images", 0)} images, {f.get("estimates", 0)} estimates, '
                 f'{f.get("truth", 0)} truth, {f.get("matched", 0)} matched')
    return '\n'.join(lines)


def _md_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    out += ['| ' + ' | '.join(row) + ' |' for row in rows]
    return out


def write_report_md(path: str | Path, scores: dict[str, Any], bag: str,
                    plots: Sequence[str]) -> Path:
    """Write report.md: Table III beside the paper, errors, frames, latency, the plots."""
    r2, chain = scores['r2_percent'], scores.get('paper_chain', {})
    chain_r2 = chain.get('r2_percent', {}) if chain.get('evaluated') else {}
    vel, acc = scores['r2_velocity_percent'], scores['r2_acceleration_percent']
    lines = [f'# Score of `{bag}`', '']
    if scores.get('valid') is False:
        # First, before any number: the numbers compare poses of different sources.
        lines += ['**This score is invalid**: the recording mixes more than one source.', '']
        lines += [f'- {reason}' for reason in scores.get('invalid_reasons', [])] + ['']
    lines += ['## Table III: R^2 (%), eq. 33', '']
    lines += _md_table(
        ['', 'ours: pixels / degrees', "ours: paper's chain (cm)", 'paper', 'velocity',
         'acceleration'],
        [[label, _num(r2.get(k)), _num(chain_r2.get(k)), _num(PAPER_TABLE3[k]),
          _num(vel.get(k)), _num(acc.get(k))] for k, label in TABLE3_ROWS])
    lines += ['', 'Overall = mean of X, Y and rotation. Angles: truth unwrapped, estimate = truth '
              '+ circular difference. Velocity and acceleration: '
              f'{scores["options"]["derivatives"]["method"]} within gap-free runs.', '']
    if chain.get('evaluated'):
        lines += [f"Paper's chain: calibration {chain['calibration']}; "
                  f"x = {_coeffs(chain['x_coeffs'])}, y = {_coeffs(chain['y_coeffs'])}, "
                  f"rotation (eq. 24) = {_coeffs(chain.get('rotation_coeffs'))}.", '']
    else:
        lines += [f"Paper's chain not evaluated: {chain.get('reason', 'n/a')}.", '']
    lines += section_3d(scores)
    before = scores.get('paper_chain_before_calibration', {})
    if before.get('evaluated') and chain.get('evaluated'):
        b, a = before['r2_percent'], chain['r2_percent']
        lines += ["Paper's chain before and after calibration (before: 0.0245 cm/px and "
                  'identity SP->GP, the shipped `tracker_pkg/config/paper_calibration.yaml`):',
                  '']
        lines += _md_table(['R^2 (%)', 'before calibration', 'after calibration'],
                           [[label, _num(b.get(k)), _num(a.get(k))] for k, label in TABLE3_ROWS])
        lines += ['']
    lines += ['## Errors', '']
    labels = [('x_px', 'x (px)'), ('y_px', 'y (px)'), ('position_px', 'position (px)'),
              ('angle_deg', 'angle (deg, circular)'), ('x_mm', 'x at truth depth (mm)'),
              ('y_mm', 'y at truth depth (mm)'), ('position_mm', 'lateral at truth depth (mm)'),
              ('position_3d_mm', '3D (mm)')]
    lines += _md_table(['quantity', 'RMSE', 'mean abs', 'max abs'],
                       [[label, _num(scores['rmse'][k], '.3f'),
                         _num(scores['mean_abs_error'][k], '.3f'),
                         _num(scores['max_abs_error'][k], '.3f')] for k, label in labels])
    f = scores['frames']
    lines += ['', '## Frames', '']
    lines += _md_table(['images', 'estimates', 'truth', 'matched', 'truth without estimate',
                        'gaps (runs of lost frames)'],
                       [[str(f['images']), str(f['estimates']), str(f['truth']),
                         str(f['matched']), str(f['truth_without_estimate']), str(f['gaps'])]])
    lines += detection_section(scores.get('detection'))
    lines += filtered_section(scores) + paper_preset_section(scores)
    lat = scores['latency']
    lines += ['', '## Latency (ms, from the recorded times)', '']
    rows = []
    comparable = lat.get('stamp_clock_comparable', True)
    for key, label in (('stamp_to_estimate_log_ms', 'estimate received - image stamp'),
                       ('truth_log_to_estimate_log_ms', 'estimate received - truth received')):
        v = lat[key]
        if key == 'stamp_to_estimate_log_ms' and not comparable:
            rows.append([label, 'n/a', 'n/a', 'n/a'])
            continue
        rows.append([label, _num(v['median']), _num(v['p95']), _num(v['max'])])
    lines += _md_table(['', 'median', 'p95', 'max'], rows)
    if not comparable:
        lines += ['', "The stamps (sim time) and the recorded times (the recorder's wall "
                  'clock) are on different clocks, so only the second row is a latency.']
    if scores.get('warnings'):
        lines += ['', '## Warnings', ''] + [f'- {w}' for w in scores['warnings']]
    if plots:
        lines += ['', '## Plots', '']
        lines += [f'![{Path(p).stem}]({Path(p).name})' for p in plots]
    out = Path(path)
    write_text_atomic(out, '\n'.join(lines) + '\n')
    return out


def detection_section(det: dict[str, Any] | None) -> list[str]:
    """Return the report's detection section (markdown lines; empty without a block)."""
    if not det:
        return []
    thr, f = det['thresholds'], det['frames']
    source = ('the visibility mask' if det['visibility_source'] == 'mask' else
              'the projected truth centre (no mask in the recording: inside the image is '
              'visible, outside hidden)')
    lines = ['', '## Detection', '',
             f'Visibility from {source}. A frame is visible when at least '
             f'{thr["visible_fraction_min"]:.0%} of the band\'s footprint is visible, hidden '
             'when none of it is (or the band is out of view), partial in between; an '
             f'estimate is correct within {thr["correct_px"]:g} px of the truth centre on a '
             f'frame that is not hidden; a flip is an angle error over {thr["flip_deg"]:g} '
             'deg.', '']
    r = det['reacquisition']
    lines += _md_table(
        ['frames (visible / partial / hidden)', 'precision (%)', 'recall (%)',
         'false detections (hidden)', 'wrong (visible)', 'missed (visible)',
         'longest lost run', 're-acquired after (frames, max)', 'never re-acquired', 'flips'],
        [[f'{f["visible"]} / {f["partial"]} / {f["hidden"]}',
          _num(det['precision_percent']), _num(det['recall_percent']),
          str(det['false_detections_hidden']), str(det['wrong_detections_visible']),
          str(det['missed_visible']), str(det['longest_lost_run_frames']),
          'n/a' if r['frames_max'] is None else str(r['frames_max']), str(r['never']),
          str(det['flips'])]])
    if det.get('not_processed') is not None:
        lines += ['', f'{det["not_processed"]} camera frames were not processed by the tracker '
                  '(no status at their stamp: lost in transport or dropped from its queue); '
                  'they are left out of precision, recall, misses and lost runs. Recall over '
                  f'every frame (end to end): {_num(det["recall_end_to_end_percent"])} %.']
    if det.get('false_detections_hidden_predicted') is not None:
        lines += ['', f'Of the false detections on hidden frames, '
                  f'{det["false_detections_hidden_predicted"]} were flagged predicted by the '
                  f'tracker and {det["false_detections_hidden_tracked"]} tracked; '
                  f'{det["estimates_predicted"]} predicted estimates in all.']
    lines += ['', 'Accuracy by visibility:', '']
    rows = []
    for name, acc in det['accuracy_by_visibility'].items():
        a = acc['r2_percent']
        rows.append([name, str(acc['frames']), _num(a['x']), _num(a['y']), _num(a['angle']),
                     _num(acc['rmse']['position_px'], '.3f'),
                     _num(acc['rmse']['angle_deg'], '.3f')])
    lines += _md_table(['frames', 'with estimate', 'R^2 x (%)', 'R^2 y (%)', 'R^2 angle (%)',
                        'RMSE (px)', 'RMSE (deg)'], rows)
    return lines


def _coeffs(values: Any) -> str:
    if not values:
        return 'n/a'
    return '[' + ', '.join(f'{v:.6g}' for v in values) + ']'
