"""
The matrix's cells, their targets and the text outputs (matrix.json, matrix.md).

Pure: a cell is read from one score.json (`cell_from_scores`); each metric is judged against
its target (`TARGETS`); a run that failed is a cell with its error and every metric failing.
"""
from __future__ import annotations

from dataclasses import dataclass
import json
import math
from pathlib import Path
from typing import Any, Callable, Sequence

from common_pkg.output_files import write_text_atomic
from validation_pkg.scoring.report import json_ready


@dataclass(frozen=True)
class Metric:
    """One column of the matrix: where its value is in score.json and its target."""

    key: str
    label: str
    fmt: str
    target: str                                 # the target in words ('' for none)
    passes: Callable[[float], bool] | None     # None: shown, not judged


def _at_least(limit: float) -> Callable[[float], bool]:
    return lambda v: v >= limit


def _at_most(limit: float) -> Callable[[float], bool]:
    return lambda v: v <= limit


METRICS: tuple[Metric, ...] = (
    Metric('r2_x', 'R^2 x (%)', '.2f', '>= 98', _at_least(98.0)),
    Metric('r2_y', 'R^2 y (%)', '.2f', '>= 98', _at_least(98.0)),
    Metric('r2_angle', 'R^2 angle (%)', '.2f', '>= 98', _at_least(98.0)),
    Metric('rmse_px', 'RMSE (px)', '.2f', '<= 2', _at_most(2.0)),
    Metric('rmse_deg', 'RMSE (deg)', '.2f', '', None),
    Metric('precision', 'precision (%)', '.1f', '', None),
    Metric('recall', 'recall (%)', '.1f', '>= 99', _at_least(99.0)),
    # Frames the tracker never processed (the machine's load, not the method): reported only.
    Metric('not_processed', 'not processed', 'd', '', None),
    Metric('false_hidden', 'false det. hidden', 'd', '0', _at_most(0)),
    Metric('flips', 'flips', 'd', '0', _at_most(0)),
)
METRICS_BY_KEY = {m.key: m for m in METRICS}


@dataclass
class Cell:
    """One scenario with one method: its values, verdicts and where its outputs are."""

    scenario: str
    method: str
    source: str                     # 'live' or 'retrack'
    values: dict[str, float]
    error: str | None = None        # the run or its scoring failed
    out_dir: str = ''
    visibility_source: str = ''
    frames: int = 0
    wall_s: float = 0.0
    strip: str | None = None

    def verdicts(self) -> dict[str, bool | None]:
        """Return per metric: True pass, False fail, None not judged (or no target)."""
        out: dict[str, bool | None] = {}
        for m in METRICS:
            value = self.values.get(m.key, math.nan)
            if m.passes is None:
                out[m.key] = None
            elif self.error is not None or value is None or not math.isfinite(value):
                out[m.key] = False
            else:
                out[m.key] = bool(m.passes(value))
        return out

    @property
    def passed(self) -> bool:
        """Return True when every judged metric meets its target."""
        return self.error is None and all(v is not False for v in self.verdicts().values())

    def failing(self) -> list[str]:
        """Return the keys of the metrics that miss their target."""
        return [k for k, v in self.verdicts().items() if v is False]


def cell_from_scores(scenario: str, method: str, source: str, scores: dict[str, Any],
                     out_dir: str = '', wall_s: float = 0.0) -> Cell:
    """Return the cell of one score.json's content."""
    r2, rmse = scores['r2_percent'], scores['rmse']
    det = scores.get('detection', {})
    values = {'r2_x': r2['x'], 'r2_y': r2['y'], 'r2_angle': r2['angle'],
              'rmse_px': rmse['position_px'], 'rmse_deg': rmse['angle_deg'],
              'precision': det.get('precision_percent', math.nan),
              'recall': det.get('recall_percent', math.nan),
              'not_processed': det.get('not_processed', math.nan),
              'false_hidden': det.get('false_detections_hidden', math.nan),
              'flips': det.get('flips', math.nan)}
    values = {k: (math.nan if v is None else float(v)) for k, v in values.items()}
    return Cell(scenario, method, source, values, out_dir=out_dir,
                visibility_source=det.get('visibility_source', ''),
                frames=int(scores.get('frames', {}).get('truth', 0)), wall_s=wall_s)


def failed_cell(scenario: str, method: str, source: str, error: str, out_dir: str = '',
                wall_s: float = 0.0) -> Cell:
    """Return the cell of a run that did not give a score."""
    return Cell(scenario, method, source, {m.key: math.nan for m in METRICS}, error=error,
                out_dir=out_dir, wall_s=wall_s)


def format_value(metric: Metric, value: float) -> str:
    """Return a cell value as text ('n/a' when undefined)."""
    if value is None or not math.isfinite(value):
        return 'n/a'
    return format(int(value) if metric.fmt == 'd' else value, metric.fmt)


def matrix_json(cells: Sequence[Cell], settings: dict[str, Any]) -> dict[str, Any]:
    """Return the content of matrix.json."""
    return {
        'settings': settings,
        'targets': {m.key: m.target for m in METRICS if m.passes is not None},
        'cells': [{'scenario': c.scenario, 'method': c.method, 'source': c.source,
                   'values': c.values, 'verdicts': c.verdicts(), 'passed': c.passed,
                   'failing': c.failing(), 'error': c.error, 'out_dir': c.out_dir,
                   'visibility_source': c.visibility_source, 'frames': c.frames,
                   'wall_s': c.wall_s, 'strip': c.strip} for c in cells],
        'passed': sum(c.passed for c in cells), 'total': len(cells),
    }


def write_matrix_json(path: Path, cells: Sequence[Cell], settings: dict[str, Any]) -> Path:
    """Write matrix.json (strict JSON: undefined values are null)."""
    write_text_atomic(path, json.dumps(json_ready(matrix_json(cells, settings)), indent=2,
                                       allow_nan=False) + '\n')
    return path


def matrix_markdown(cells: Sequence[Cell], settings: dict[str, Any]) -> str:
    """Return matrix.md: one row per scenario and method, failing values in bold."""
    header = ['scenario', 'method'] + [m.label for m in METRICS] + ['pass']
    lines = ['# Robustness matrix', '',
             f'Command: `{settings.get("command", "run_matrix")}`; '
             f'{settings.get("duration_s", 0):g} s of sim time per scenario; the live pipeline '
             f'with the {settings.get("live_method", "fast")} method, '
             'the other method by retrack_bag on the same recording; '
             f'{settings.get("jobs", 1)} pipeline(s) at a time, '
             f'{settings.get("wall_s", 0):.0f} s of wall time in all.'
             + (f' Rescored from its recordings by `{settings["rescore_command"]}`.'
                if settings.get('rescore_command') else ''), '',
             'Targets: ' + '; '.join(f'{m.label} {m.target}'
                                     for m in METRICS if m.passes is not None)
             + ". A failing value is in bold. Recall is the method's, over the frames the "
             'tracker processed; not processed counts the camera frames it never got to (image '
             'lost in transport or dropped from its frame queue under load: the machine, not '
             'the method), reported, not judged (n/a: no status topic in the recording).',
             '', '| ' + ' | '.join(header) + ' |', '|' + '|'.join('---' for _ in header) + '|']
    for c in cells:
        verdicts = c.verdicts()
        row = [c.scenario, f'{c.method} ({c.source})']
        for m in METRICS:
            text = format_value(m, c.values.get(m.key, math.nan))
            row.append(f'**{text}**' if verdicts[m.key] is False else text)
        row.append('yes' if c.passed else 'no')
        lines.append('| ' + ' | '.join(row) + ' |')
    errors = [c for c in cells if c.error]
    if errors:
        lines += ['', '## Runs without a score', '']
        lines += [f'- {c.scenario} / {c.method}: {c.error}' for c in errors]
    strips = [c for c in cells if c.strip]
    if strips:
        lines += ['', '## Worst frames of the failing cells', '',
                  'Truth in yellow (centre and direction toward the tip), estimate in '
                  'magenta; each frame is labelled with its index, visibility and errors.', '']
        for c in strips:
            lines += [f'### {c.scenario} / {c.method}', '',
                      f'![{c.scenario} {c.method}]({c.strip})', '']
    sources = sorted({c.visibility_source for c in cells if c.visibility_source})
    if sources:
        lines += ['', f'Visibility from: {", ".join(sources)} (see docs/scoring.md).']
    return '\n'.join(lines) + '\n'
